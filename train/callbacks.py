"""Callbacks: validation with tracking metrics (an ``EvalCallback``), checkpoints that survive a hard kill
(:mod:`train.rundir`) and training-episode metrics."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.evaluation import evaluate_policy

from train.faults import pause_point
from train.rundir import EVAL_CSV, read_eval_csv, save_best, write_csv_rows  # noqa: F401 - read_eval_csv re-exported

EVAL_CSV_FIELDS = ("timesteps", "wall_time_s", "mean_reward", "std_reward", "pos_rmse", "pos_rmse_std", "att_rmse",
                   "pos_rmse_tc", "pos_rmse_ss", "att_rmse_tc", "att_rmse_ss", "effort", "effort_request",
                   "saturated_fraction", "residual_flip_rate", "n_episodes")


class ResidualEvalCallback(EvalCallback):
    """Validation during training: every ``eval_every`` steps (counted in ``num_timesteps``, so a resumed run
    evaluates at the same steps as an unbroken one) and at step 0 of a fresh run (the zero residual, i.e. the
    base controller). Logs the true position/attitude RMSE and the applied and requested efforts
    (``eval/pos_rmse``...), writes a row per evaluation to ``eval_metrics.csv`` (the whole file atomically) and
    saves a new best model atomically (:func:`train.rundir.save_best`). The best return so far is read back from
    the rows on resume.
    """

    def __init__(self, eval_env: Any, *, n_eval_episodes: int, eval_every: int, run_dir: str | os.PathLike,
                 deterministic: bool = True, verbose: int = 0, wall_time_offset: float = 0.0) -> None:
        super().__init__(eval_env, n_eval_episodes=n_eval_episodes, eval_freq=1, log_path=None,
                         best_model_save_path=None, deterministic=deterministic, verbose=verbose, warn=False)
        self.eval_every = int(eval_every)
        self.run_dir = Path(run_dir)
        self.csv_path = self.run_dir / EVAL_CSV
        self.wall_time_offset = wall_time_offset
        self._episode_metrics: list[dict[str, float]] = []
        self._t0 = time.time()
        rows = read_eval_csv(self.csv_path)
        if rows:
            self.best_mean_reward = max(float(r["mean_reward"]) for r in rows)

    def _on_training_start(self) -> None:
        self._t0 = time.time()
        if self.num_timesteps == 0 and not read_eval_csv(self.csv_path):
            self.evaluate()

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        super()._log_success_callback(locals_, globals_)
        if locals_["done"]:
            m = locals_["info"].get("episode_metrics")
            if m is not None:
                self._episode_metrics.append(m)

    def _on_step(self) -> bool:
        if self.eval_every > 0 and self.num_timesteps % self.eval_every == 0:
            self.evaluate()
        return True

    def evaluate(self) -> dict[str, Any]:
        """Run the validation episodes now; returns the row written to ``eval_metrics.csv``."""
        self._episode_metrics = []
        rewards, _ = evaluate_policy(self.model, self.eval_env, n_eval_episodes=self.n_eval_episodes,
                                     deterministic=self.deterministic, return_episode_rewards=True, warn=False,
                                     callback=self._log_success_callback)
        pause_point("eval")
        row = self._row(np.asarray(rewards, dtype=float), self._episode_metrics)
        write_csv_rows(self.csv_path, EVAL_CSV_FIELDS, [*read_eval_csv(self.csv_path), row])
        self.last_mean_reward = row["mean_reward"]
        if row["mean_reward"] > self.best_mean_reward:
            self.best_mean_reward = row["mean_reward"]
            save_best(self.model, self.run_dir)
        for key in ("mean_reward", "pos_rmse", "att_rmse", "effort", "effort_request"):
            self.logger.record(f"eval/{key}", row[key])
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        self.logger.dump(self.num_timesteps)
        if self.verbose:
            print(f"[eval] t={row['timesteps']} pos_rmse={row['pos_rmse']:.4f} m, t>=Tc {row['pos_rmse_tc']:.4f}, "
                  f"t>=t_ss {row['pos_rmse_ss']:.4f}; att t>=Tc {row['att_rmse_tc']:.4f} rad; "
                  f"effort applied {row['effort']:.0f}, requested {row['effort_request']:.0f}; "
                  f"reward={row['mean_reward']:.2f}", flush=True)
        return row

    def _row(self, rewards: np.ndarray, ms: list[dict[str, float]]) -> dict[str, Any]:
        def mean(key: str) -> float:  # over every episode (a diverged one makes it inf)
            return float(np.mean([m[key] for m in ms])) if ms else float("nan")

        return {"timesteps": self.num_timesteps,
                "wall_time_s": round(self.wall_time_offset + time.time() - self._t0, 2),
                "mean_reward": float(rewards.mean()), "std_reward": float(rewards.std()),
                "pos_rmse": mean("pos_rmse"),
                "pos_rmse_std": float(np.std([m["pos_rmse"] for m in ms])) if ms else float("nan"),
                "att_rmse": mean("att_rmse"),
                **{k: _mean_or_nan([m.get(k, np.nan) for m in ms])
                   for k in ("pos_rmse_tc", "pos_rmse_ss", "att_rmse_tc", "att_rmse_ss")},
                "effort": mean("effort"), "effort_request": mean("effort_request"),
                "saturated_fraction": mean("saturated_fraction"),
                "residual_flip_rate": _mean_or_nan([m.get("residual_flip_rate", np.nan) for m in ms]),
                "n_episodes": len(rewards)}


class RunCheckpointCallback(BaseCallback):
    """A checkpoint every ``every`` steps (at multiples of ``every`` in ``num_timesteps``, so a resumed run keeps
    the schedule), taken between rollouts: after the learner's update, with the replay buffer holding every
    transition so far. ``save(model)`` writes it (:func:`train.rundir.save_checkpoint` with the run's state)."""

    def __init__(self, every: int, save: Any, start_steps: int = 0) -> None:
        super().__init__()
        self.every = int(every)
        self.save = save
        self._last = int(start_steps)

    def _on_rollout_start(self) -> None:
        if self.every > 0 and self.num_timesteps // self.every > self._last // self.every:
            self.save(self.model)
            self._last = self.num_timesteps

    def _on_step(self) -> bool:
        return True


def _mean_or_nan(values: list[float]) -> float:
    """Mean of the finite values (a window that starts after a short episode's end has none): NaN if none."""
    finite = [v for v in values if np.isfinite(v)]
    return float(np.mean(finite)) if finite else float("nan")


class EpisodeMetricsCallback(BaseCallback):
    """Logs the mean true position RMSE / effort of recently finished training episodes (``train/pos_rmse``...)."""

    def __init__(self, window: int = 100) -> None:
        super().__init__()
        self.window = window
        self._buf: list[dict[str, float]] = []

    def _on_step(self) -> bool:
        pause_point("step")
        for info in self.locals.get("infos", []):
            m = info.get("episode_metrics")
            if m is not None:
                self._buf.append(m)
        self._buf = self._buf[-self.window:]
        if self._buf and self.n_calls % 50 == 0:
            self.logger.record("train/pos_rmse", float(np.mean([m["pos_rmse"] for m in self._buf])))
            self.logger.record("train/effort", float(np.mean([m["effort"] for m in self._buf])))
        return True
