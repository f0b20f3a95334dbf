"""Measure M4 against M4 + residual on identical held-out episodes (batched through the native vector env).

    python -m evaluate compare                            # the shipped policy, the first 100 field test seeds
    python -m evaluate compare --policy runs/sac/policy_best.json --json out.json

Both controllers run the same episodes through :mod:`evaluate`'s runner (same seeds: same plant, current,
noise and initial pose; checked by the episodes' fingerprints), and the metrics are :mod:`evaluate.metrics.tracking`':

* total position RMSE ``sqrt(mean_t |p - p_d|^2)`` (= ``sqrt(E_x^2 + E_y^2 + E_z^2)`` of the per-DOF RMSEs) over
  the whole run, and over the scenario's steady-state window ``t >= t_ss`` (same windows for both methods);
* control effort ``int ||tau_applied||^2 dt`` (zero-order hold), and the saturated fraction;
* the paired mean difference (residual - M4) over episodes with a Student-t 95 % CI, and relative changes.

The episodes are the scenario's ``test_seeds``, which training and checkpoint choice (``validation_seeds``)
never see. ``--exclude-first K`` also reports the episodes after the first ``K`` (default 0: off).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from rov_gym.scenarios import get_scenario


def episode_metrics(result: Any) -> dict[str, np.ndarray]:
    """The figures this comparison reports, per episode, from an :class:`evaluate.engine.runner.RunResult`."""
    met = result.metrics
    return {
        "pos_rmse": result.windowed("rmse_position", "whole"),
        "pos_rmse_ss": result.windowed("rmse_position", "ss"),
        "att_rmse": result.windowed("rmse_attitude", "whole"),
        "rmse_dof": result.windowed("rmse", "whole"),
        "effort": met["effort_applied"],
        "saturated_fraction": met["saturated_fraction"],
        "diverged": np.asarray(met["diverged"], dtype=float),
    }


def paired(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    from evaluate.metrics.tracking import paired_difference_ci

    d = paired_difference_ci(a, b)
    ma = float(np.mean(a))
    return {"m4": ma, "residual": float(np.mean(b)), "diff": float(d["mean"]), "ci_low": float(d["low"]),
            "ci_high": float(d["high"]), "relative": float(d["relative"]),
            "ci_relative_low": float(d["relative_low"]), "ci_relative_high": float(d["relative_high"]),
            "n": int(d["n"])}


def compare(policy_path: str | None = None, scenario: str = "field", episodes: int = 100, batch: int = 100,
            exclude_first: int = 0) -> dict[str, Any]:
    from agents.residual import PRETRAINED
    from evaluate.engine.runner import RunSpec, check_identical_episodes
    from evaluate.engine.tasks import run_many

    sc = get_scenario(scenario)
    seeds = list(sc.test_seeds[:episodes])  # reported figures: test seeds, never used for training or selection
    if len(seeds) < episodes:
        raise SystemExit(f"scenario {scenario!r} has only {len(sc.test_seeds)} test seeds")
    path = policy_path or str(PRETRAINED)
    runs = {"m4": RunSpec(scenario, "M4", seeds=seeds, label="M4", experiment="compare"),
            "residual": RunSpec(scenario, {"name": "M4+residual", "path": path}, seeds=seeds, label="M4+residual",
                                experiment="compare")}
    wall: dict[str, float] = {}
    results = {}
    for key, spec in runs.items():
        t0 = time.time()
        (results[key],) = run_many([spec], progress=False, batch_size=batch)
        wall[key] = round(time.time() - t0, 1)
    if not check_identical_episodes(list(results.values()))["all"]:
        raise RuntimeError("M4 and M4 + residual did not see identical episodes")
    mb, mr = episode_metrics(results["m4"]), episode_metrics(results["residual"])
    keys = ("pos_rmse", "pos_rmse_ss", "att_rmse", "effort", "saturated_fraction")
    report: dict[str, Any] = {
        "policy": path, "scenario": scenario, "seeds": f"test_seeds[0:{episodes}] ({seeds[0]}..{seeds[-1]})",
        "t_ss": sc.t_ss, "wall_time_s": wall,
        "diverged": {"m4": int(mb["diverged"].sum()), "residual": int(mr["diverged"].sum())},
        "all": {k: paired(mb[k], mr[k]) for k in keys},
        "rmse_dof": {"m4": np.nanmean(mb["rmse_dof"], 0).tolist(), "residual": np.nanmean(mr["rmse_dof"], 0).tolist()},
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
    p = argparse.ArgumentParser(prog="python -m evaluate compare", description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", default=None, help="exported .json, training dir or SB3 .zip (default: shipped)")
    p.add_argument("--scenario", default="field")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--batch", type=int, default=100, help="episodes simulated together")
    p.add_argument("--exclude-first", type=int, default=0)
    p.add_argument("--json", default=None, help="write the full report here")
    args = p.parse_args(argv)
    rep = compare(args.policy, args.scenario, args.episodes, args.batch, args.exclude_first)
    print(format_report(rep))
    if args.json:
        Path(args.json).write_text(json.dumps(rep, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
