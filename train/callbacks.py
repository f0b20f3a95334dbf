"""Callbacks: evaluation with tracking metrics (an ``EvalCallback``) and training-episode metrics."""

from __future__ import annotations

import csv
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

EVAL_CSV_FIELDS = ("timesteps", "wall_time_s", "mean_reward", "std_reward", "pos_rmse", "pos_rmse_std", "att_rmse",
                   "pos_rmse_tc", "pos_rmse_ss", "att_rmse_tc", "att_rmse_ss", "effort", "saturated_fraction",
                   "n_episodes")


class ResidualEvalCallback(EvalCallback):
    """``EvalCallback`` that also logs the true position/attitude RMSE and effort of the evaluation episodes
    (``eval/pos_rmse``...), appends a row per evaluation to ``eval_metrics.csv`` and evaluates once at the start
    of training (step 0 of a fresh run = the zero residual, i.e. M4). Keeps ``best_mean_reward`` across resumes.
    """

    def __init__(self, *args: Any, csv_path: str | os.PathLike, wall_time_offset: float = 0.0,
                 evaluate_at_start: bool = True, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.csv_path = Path(csv_path)
        self.wall_time_offset = wall_time_offset
        self.evaluate_at_start = evaluate_at_start
        self._episode_metrics: list[dict[str, float]] = []
        self._t0 = time.time()
        if self.csv_path.exists():
            rows = read_eval_csv(self.csv_path)
            if rows:
                self.best_mean_reward = max(float(r["mean_reward"]) for r in rows)

    def _on_training_start(self) -> None:
        self._t0 = time.time()
        if self.evaluate_at_start:
            done_steps = {int(float(r["timesteps"])) for r in read_eval_csv(self.csv_path)}
            if self.num_timesteps not in done_steps:
                self._evaluate_now()

    def _evaluate_now(self) -> None:
        n_calls, self.n_calls = self.n_calls, 0  # n_calls % eval_freq == 0
        try:
            self._on_step()
        finally:
            self.n_calls = n_calls

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        super()._log_success_callback(locals_, globals_)
        if locals_["done"]:
            m = locals_["info"].get("episode_metrics")
            if m is not None:
                self._episode_metrics.append(m)
                self.logger.record("eval/pos_rmse", float(np.mean([e["pos_rmse"] for e in self._episode_metrics])))
                self.logger.record("eval/att_rmse", float(np.mean([e["att_rmse"] for e in self._episode_metrics])))
                self.logger.record("eval/effort", float(np.mean([e["effort"] for e in self._episode_metrics])))

    def _on_step(self) -> bool:
        n_before = len(self.evaluations_timesteps)
        due = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        if due:
            self._episode_metrics = []
        cont = super()._on_step()
        if due and len(self.evaluations_timesteps) > n_before:
            rewards = np.asarray(self.evaluations_results[-1], dtype=float)
            ms = self._episode_metrics
            row = {
                "timesteps": self.num_timesteps,
                "wall_time_s": round(self.wall_time_offset + time.time() - self._t0, 2),
                "mean_reward": float(rewards.mean()), "std_reward": float(rewards.std()),
                "pos_rmse": float(np.mean([m["pos_rmse"] for m in ms])) if ms else float("nan"),
                "pos_rmse_std": float(np.std([m["pos_rmse"] for m in ms])) if ms else float("nan"),
                "att_rmse": float(np.mean([m["att_rmse"] for m in ms])) if ms else float("nan"),
                **{k: _mean_or_nan([m.get(k, np.nan) for m in ms])
                   for k in ("pos_rmse_tc", "pos_rmse_ss", "att_rmse_tc", "att_rmse_ss")},
                "effort": float(np.mean([m["effort"] for m in ms])) if ms else float("nan"),
                "saturated_fraction": float(np.mean([m["saturated_fraction"] for m in ms])) if ms else float("nan"),
                "n_episodes": len(rewards),
            }
            new = not self.csv_path.exists()
            with self.csv_path.open("a", newline="") as f:
                w = csv.DictWriter(f, fieldnames=EVAL_CSV_FIELDS)
                if new:
                    w.writeheader()
                w.writerow(row)
            if self.verbose:
                print(f"[eval] t={row['timesteps']} pos_rmse={row['pos_rmse']:.4f} m, t>=Tc {row['pos_rmse_tc']:.4f}, "
                      f"t>=t_ss {row['pos_rmse_ss']:.4f}; att t>=Tc {row['att_rmse_tc']:.4f} rad; "
                      f"effort={row['effort']:.0f} reward={row['mean_reward']:.2f}", flush=True)
        return cont


def _mean_or_nan(values: list[float]) -> float:
    """Mean of the finite values (a window that starts after a short episode's end has none): NaN if none."""
    finite = [v for v in values if np.isfinite(v)]
    return float(np.mean(finite)) if finite else float("nan")


def read_eval_csv(path: str | os.PathLike) -> list[dict[str, str]]:
    p = Path(path)
    if not p.exists():
        return []
    with p.open() as f:
        return list(csv.DictReader(f))


class EpisodeMetricsCallback(BaseCallback):
    """Logs the mean true position RMSE / effort of recently finished training episodes (``train/pos_rmse``...)."""

    def __init__(self, window: int = 100) -> None:
        super().__init__()
        self.window = window
        self._buf: list[dict[str, float]] = []

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", []):
            m = info.get("episode_metrics")
            if m is not None:
                self._buf.append(m)
        self._buf = self._buf[-self.window:]
        if self._buf and self.n_calls % 50 == 0:
            self.logger.record("train/pos_rmse", float(np.mean([m["pos_rmse"] for m in self._buf])))
            self.logger.record("train/effort", float(np.mean([m["effort"] for m in self._buf])))
        return True
