"""Measure M4 against M4 + residual on identical held-out episodes (batched through the native vector env).

    python -m train.compare                                   # the shipped policy, all 100 field eval seeds
    python -m train.compare --policy runs/sac/policy_best.json --json out.json

Both controllers run the same episodes: environment ``i`` of a batch is reset with the same eval seed for
both (same plant, current, noise and initial pose). Per episode it records the true state at every control
step (``t = 0, dt, ..., T``) and the applied wrench, and computes (with :mod:`evaluate.metrics`):

* total position RMSE ``sqrt(mean_t |p - p_d|^2)`` (= ``sqrt(E_x^2 + E_y^2 + E_z^2)`` of the per-DOF RMSEs) over
  the whole run, and over the scenario's steady-state window ``t >= t_ss`` (same windows for both methods);
* control effort ``int ||tau_applied||^2 dt`` (zero-order hold), and the saturated fraction;
* the paired mean difference (residual - M4) over episodes with a Student-t 95 % CI, and relative changes.

``--exclude-first K`` also reports the episodes after the first ``K`` eval seeds (by default the 20 that
training's ``EvalCallback`` used to pick the best model), so that model selection cannot flatter the figure.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from rov_gym.scenarios import get_scenario
from rov_gym.vector_env import ROVTrackVectorEnv


def rollout(make_policy: Any, seeds: list[int], scenario: str = "field", batch: int = 100) -> dict[str, np.ndarray]:
    """Run ``make_policy(env)`` on the episodes ``seeds``; returns errors ``(n, T+1, 6)``, wrench ``(n, T+1, 6)``,
    saturation ``(n, T+1)``, ``t (T+1,)`` and ``diverged (n,)`` (a diverged episode keeps its last state)."""
    out: dict[str, list[np.ndarray]] = {"e": [], "tau": [], "sat": [], "diverged": []}
    t = None
    for start in range(0, len(seeds), batch):
        chunk = seeds[start:start + batch]
        env = ROVTrackVectorEnv(len(chunk), scenario=scenario, autoreset_mode="disabled")
        policy = make_policy(env)
        obs, info = env.reset(seed=list(chunk))
        n, T = len(chunk), env.n_steps
        e = np.zeros((n, T + 1, 6))
        tau = np.zeros((n, T + 1, 6))
        sat = np.zeros((n, T + 1), dtype=bool)
        e[:, 0] = info["eta"] - info["eta_d"]
        alive = np.ones(n, dtype=bool)
        start_flags = np.ones(n, dtype=bool)
        for k in range(1, T + 1):
            action, _ = policy.predict(obs, episode_start=start_flags, deterministic=True)
            start_flags = np.zeros(n, dtype=bool)
            obs, _, term, trunc, info = env.step(action)
            e[alive, k] = (info["eta"] - info["eta_d"])[alive]
            tau[alive, k] = info["tau_applied"][alive]
            sat[alive, k] = info["saturated"][alive]
            if (~alive).any():  # hold a diverged episode at its last error
                e[~alive, k] = e[~alive, k - 1]
            alive &= ~term
        out["e"].append(e)
        out["tau"].append(tau)
        out["sat"].append(sat)
        out["diverged"].append(~alive)
        t = np.arange(T + 1) * env.dt
    res = {k: np.concatenate(v) for k, v in out.items()}
    e = res["e"]
    e[..., 3:] = (e[..., 3:] + np.pi) % (2 * np.pi) - np.pi
    res["t"] = t
    return res


def episode_metrics(run: dict[str, np.ndarray], t_ss: float) -> dict[str, np.ndarray]:
    from evaluate.metrics import control_effort, rmse

    t, e, tau = run["t"], run["e"], run["tau"]
    r_all = rmse(e, t, 0.0)
    r_ss = rmse(e, t, t_ss)
    return {
        "pos_rmse": np.sqrt(np.sum(r_all[:, :3] ** 2, axis=1)),
        "pos_rmse_ss": np.sqrt(np.sum(r_ss[:, :3] ** 2, axis=1)),
        "att_rmse": np.sqrt(np.sum(r_all[:, 3:] ** 2, axis=1)),
        "rmse_dof": r_all,
        "effort": control_effort(tau, t),
        "saturated_fraction": run["sat"][:, 1:].mean(axis=1),
        "diverged": run["diverged"].astype(float),
    }


def paired(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    from evaluate.metrics import paired_difference_ci

    d = paired_difference_ci(a, b)
    ma = float(np.mean(a))
    return {"m4": ma, "residual": float(np.mean(b)), "diff": float(d["mean"]), "ci_low": float(d["low"]),
            "ci_high": float(d["high"]), "relative": float(d["relative"]),
            "ci_relative_low": float(d["low"]) / ma, "ci_relative_high": float(d["high"]) / ma, "n": int(d["n"])}


def compare(policy_path: str | None = None, scenario: str = "field", episodes: int = 100, batch: int = 100,
            exclude_first: int = 20) -> dict[str, Any]:
    from agents import make_policy
    from agents.residual import PRETRAINED, ResidualPolicy

    sc = get_scenario(scenario)
    seeds = list(sc.eval_seeds[:episodes])
    if len(seeds) < episodes:
        raise SystemExit(f"scenario {scenario!r} has only {len(sc.eval_seeds)} eval seeds")
    path = policy_path or str(PRETRAINED)
    t0 = time.time()
    base_run = rollout(lambda env: make_policy("M4", env), seeds, scenario, batch)
    t1 = time.time()
    res_run = rollout(lambda env: ResidualPolicy.load(path, env), seeds, scenario, batch)
    t2 = time.time()
    mb, mr = episode_metrics(base_run, sc.t_ss), episode_metrics(res_run, sc.t_ss)
    keys = ("pos_rmse", "pos_rmse_ss", "att_rmse", "effort", "saturated_fraction")
    report: dict[str, Any] = {
        "policy": path, "scenario": scenario, "seeds": f"eval_seeds[0:{episodes}] ({seeds[0]}..{seeds[-1]})",
        "t_ss": sc.t_ss, "wall_time_s": {"m4": round(t1 - t0, 1), "residual": round(t2 - t1, 1)},
        "diverged": {"m4": int(mb["diverged"].sum()), "residual": int(mr["diverged"].sum())},
        "all": {k: paired(mb[k], mr[k]) for k in keys},
        "rmse_dof": {"m4": mb["rmse_dof"].mean(0).tolist(), "residual": mr["rmse_dof"].mean(0).tolist()},
    }
    if 0 < exclude_first < episodes - 1:
        sl = slice(exclude_first, None)
        report[f"excluding_first_{exclude_first}"] = {k: paired(mb[k][sl], mr[k][sl]) for k in keys}
    report["per_episode"] = {"seed": seeds, "m4_pos_rmse": mb["pos_rmse"].tolist(),
                             "residual_pos_rmse": mr["pos_rmse"].tolist(), "m4_effort": mb["effort"].tolist(),
                             "residual_effort": mr["effort"].tolist()}
    return report


def format_report(rep: dict[str, Any]) -> str:
    lines = [f"policy: {rep['policy']}", f"scenario {rep['scenario']}, {rep['seeds']}, diverged {rep['diverged']}"]
    for part in [k for k in rep if k == "all" or k.startswith("excluding")]:
        n = rep[part]["pos_rmse"]["n"]
        lines.append(f"-- {part} ({n} episodes): M4 vs M4+residual, paired diff (residual - M4) [95% CI]")
        for k, label in (("pos_rmse", "position RMSE, whole run (m)"),
                         ("pos_rmse_ss", f"position RMSE, t>={rep['t_ss']:g}s (m)"),
                         ("att_rmse", "attitude RMSE, whole run (rad)"), ("effort", "effort int||tau||^2 dt"),
                         ("saturated_fraction", "saturated fraction")):
            r = rep[part][k]
            lines.append(f"  {label:34s} {r['m4']:.5g} -> {r['residual']:.5g}   diff {r['diff']:+.4g} "
                         f"[{r['ci_low']:+.4g}, {r['ci_high']:+.4g}]   {100 * r['relative']:+.2f}% "
                         f"[{100 * r['ci_relative_low']:+.2f}%, {100 * r['ci_relative_high']:+.2f}%]")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m train.compare", description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", default=None, help="exported .json, training dir or SB3 .zip (default: shipped)")
    p.add_argument("--scenario", default="field")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--batch", type=int, default=100, help="episodes simulated together")
    p.add_argument("--exclude-first", type=int, default=20)
    p.add_argument("--json", default=None, help="write the full report here")
    args = p.parse_args(argv)
    rep = compare(args.policy, args.scenario, args.episodes, args.batch, args.exclude_first)
    print(format_report(rep))
    if args.json:
        Path(args.json).write_text(json.dumps(rep, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
