"""Score policies across the reference suite: ``python -m evaluate benchmark --policies ... --out DIR``.

Every task runs on its published test seeds (``--seeds`` replaces them for every task), each policy on the same
episodes, through the one runner (:func:`evaluate.engine.ray_backend.run_specs`: worker processes or ``--backend ray``).
A task is a scenario name (default: the suite's per-family tasks, :data:`rov_gym.suite.BENCHMARK_TASKS`, the
held-out family included) or a user's reference ``module:Name`` / ``file.py:Name`` (run under ``field`` on the
first :data:`rov_gym.suite.N_TEST` of ``field``'s test seeds). Writes into ``DIR`` (refused if it exists, unless
``--overwrite``):

* ``leaderboard.md`` / ``.csv`` / ``.json``: the leaderboard (aggregate across tasks, the training families and the
  held-out one apart) and one table per task: diverged episodes, position RMSE over the whole run, ``t >= Tc``
  and ``t >= t_ss``, attitude RMSE over the same windows, effort, each with its paired per-episode difference
  against M4 (relative, 95 % Student-t CI, :func:`evaluate.metrics.tracking.paired_difference_ci`);
* ``benchmark.png``: the per-task score of every policy with its CI, and the aggregate;
* ``config.json``: tasks, seeds, policies, scenario overrides, versions, git revision, command, machine, wall time.

Score of a task: position RMSE over ``t >= t_ss`` relative to M4, ``1 - mean(RMSE) / mean(RMSE_M4)`` over the
episodes where neither diverged (positive: better than M4), with the paired CI. Aggregate: per episode the
improvement ``1 - RMSE / RMSE_M4`` clipped to ``[-1, 1]`` (a diverged episode scores -1, one where only M4
diverged +1, both 0), its interquartile mean over all (task, episode) pairs with a stratified-bootstrap 95 % CI
(tasks are the strata: :func:`evaluate.metrics.rl_stats.stratified_bootstrap_ci`).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from evaluate.cli_common import (
    add_backend_arguments,
    backend_kwargs,
    parse_sets,
    prepare_out_dir,
    results_directory,
    run_checked,
    seed_item,
    seed_list,
    validate_runs,
)
from evaluate.engine.policies import jsonable
from evaluate.engine.provenance import provenance
from evaluate.engine.runner import RunResult, RunSpec
from evaluate.metrics.rl_stats import iqm, stratified_bootstrap_ci
from evaluate.output.tables import csv_text, markdown_table
from evaluate.studies.learned import COLUMNS, compare, per_episode

DEFAULT_POLICIES = ("M1", "M2", "M3", "M4", "M4+residual", "PPO", "SAC")
BASE = "M4"
#: The score: this column of :data:`evaluate.learned.COLUMNS` (position RMSE, t >= t_ss).
SCORE = "pos_ss"
#: Bootstrap replicates of the aggregate's CI.
BOOTSTRAP_REPS = 2000
#: Storage rate of the time series (the metrics use every step; nothing here plots a time series).
DECIMATE = 100


@dataclass(frozen=True)
class BenchmarkTask:
    """One task: a scenario (with overrides) over seeds; ``held_out`` marks the family no training default uses."""

    name: str
    scenario: str
    seeds: tuple[int, ...]
    overrides: Mapping[str, Any] = field(default_factory=dict)
    held_out: bool = False


def resolve_tasks(names: Sequence[str] | None, seeds: Sequence[int] | None,
                  sets: Mapping[str, Any] | None = None) -> list[BenchmarkTask]:
    """The tasks of ``--tasks`` (scenario names or ``module:Name`` references), each with its seeds.

    Raises:
        ValueError: an unknown task (the message lists the scenarios), a task given twice, a bad override.
    """
    from rov_gym import available_scenarios, get_scenario
    from rov_gym.references.user import is_import_name
    from rov_gym.suite import BENCHMARK_TASKS, HELD_OUT_TASK, N_TEST

    sets = dict(sets or {})
    names = list(names or BENCHMARK_TASKS)
    if len(set(names)) != len(names):
        raise ValueError(f"--tasks names a task twice: {names}")
    tasks = []
    for name in names:
        if is_import_name(name):
            scenario, overrides = "field", {**sets, "trajectory": name}
            default = get_scenario("field").test_seeds[:N_TEST]
        elif name in available_scenarios():
            scenario, overrides = name, sets
            default = get_scenario(name).test_seeds
        else:
            raise ValueError(f"unknown task {name!r}: a scenario from {available_scenarios()} or a reference "
                             "'module:Name' / 'file.py:Name'")
        get_scenario(scenario, **overrides)  # bad overrides fail here, before any simulation
        task_seeds = tuple(int(s) for s in (seeds or default))
        if not task_seeds:
            raise ValueError(f"task {name!r} publishes no test seeds: pass --seeds")
        tasks.append(BenchmarkTask(name, scenario, task_seeds, overrides, held_out=name == HELD_OUT_TASK))
    return tasks


def benchmark_specs(tasks: Sequence[BenchmarkTask], policies: Sequence[str]) -> list[RunSpec]:
    """One :class:`RunSpec` per (task, policy); M4 (the base of every paired score) is added if not given."""
    labels = list(policies) if BASE in policies else [*policies, BASE]
    return [RunSpec(t.scenario, p, seeds=list(t.seeds), overrides=dict(t.overrides), variant=t.name,
                    experiment="benchmark", label=p, decimate=DECIMATE) for t in tasks for p in labels]


def episode_improvement(base: Mapping[str, np.ndarray], other: Mapping[str, np.ndarray]) -> np.ndarray:
    """Per episode ``1 - RMSE / RMSE_M4`` of the score column, clipped to [-1, 1]; divergence as the docstring says."""
    b, x = np.asarray(base[SCORE], dtype=float), np.asarray(other[SCORE], dtype=float)
    bd, xd = np.asarray(base["diverged"], bool), np.asarray(other["diverged"], bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        score = np.clip(1.0 - x / b, -1.0, 1.0)
    score = np.where(xd, -1.0, score)
    score = np.where(bd & ~xd, 1.0, score)
    return np.where(bd & xd, 0.0, score)


def summarize(tasks: Sequence[BenchmarkTask], policies: Sequence[str], results: Sequence[RunResult]
              ) -> dict[str, Any]:
    """Per-task tables, per-task scores and the aggregates, from the results of :func:`benchmark_specs`."""
    by_key = {(r.spec.variant_name, r.label): r for r in results}
    per_task: dict[str, Any] = {}
    improvements: dict[str, list[np.ndarray]] = {p: [] for p in policies}
    held_out = {p: [] for p in policies}
    for t in tasks:
        eps = {p: per_episode(by_key[(t.name, p)]) for p in (*policies, BASE) if (t.name, p) in by_key}
        base = eps[BASE]
        rows = {}
        for p in policies:
            e = eps[p]
            vs = compare(base, e) if p != BASE else None
            rows[p] = {"n": int(e["diverged"].size), "diverged": int(e["diverged"].sum()),
                       "mean": {c[0]: _nanmean(e[c[0]]) for c in COLUMNS}, "vs_m4": vs,
                       "score": _score(vs)}
            imp = episode_improvement(base, e)
            (held_out[p] if t.held_out else improvements[p]).append(imp)
        per_task[t.name] = {"scenario": t.scenario, "held_out": t.held_out, "seeds": list(t.seeds), "rows": rows}
    aggregate = {p: {"all": _aggregate(improvements[p] + held_out[p]), "training": _aggregate(improvements[p]),
                     "held_out": _aggregate(held_out[p])} for p in policies}
    return {"tasks": per_task, "aggregate": aggregate}


def _nanmean(x: np.ndarray) -> float | None:
    x = np.asarray(x, dtype=float)
    return float(np.nanmean(x)) if np.isfinite(x).any() else None


def _score(vs: Mapping[str, Any] | None) -> dict[str, float]:
    """The task score ``1 - mean / mean_M4`` of :data:`SCORE` with its paired CI (the base scores 0)."""
    if vs is None:
        return {"value": 0.0, "low": 0.0, "high": 0.0}
    rel = vs[SCORE]
    return {"value": -rel["relative"], "low": -rel["high"], "high": -rel["low"]}


def _aggregate(columns: Sequence[np.ndarray]) -> dict[str, float] | None:
    """IQM with a stratified-bootstrap CI over the (episode, task) matrix (the first ``min`` episodes of each task)."""
    if not columns:
        return None
    n = min(len(c) for c in columns)
    x = np.stack([c[:n] for c in columns], axis=1)
    low, high = stratified_bootstrap_ci(x, iqm, reps=BOOTSTRAP_REPS)
    return {"iqm": iqm(x), "iqm_low": low, "iqm_high": high, "mean": float(x.mean()), "n_runs": int(x.shape[0]),
            "n_tasks": int(x.shape[1])}


# --------------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------------
def _pct(d: Mapping[str, float] | None, keys: tuple[str, str, str] = ("value", "low", "high")) -> str:
    if d is None or not all(np.isfinite(d.get(k, np.nan)) for k in keys):
        return "–"
    v, lo, hi = (100 * d[k] for k in keys)
    return f"{v:+.1f} % [{lo:+.1f}, {hi:+.1f}]"


def _iqm(d: Mapping[str, float] | None) -> str:
    return _pct(d, ("iqm", "iqm_low", "iqm_high"))


def _fmt(v: float | None, rel: Mapping[str, float] | None = None) -> str:
    if v is None:
        return "–"
    text = f"{v:.4g}"
    if rel is not None and np.isfinite(rel["relative"]):
        text += f" ({100 * rel['relative']:+.1f} % [{100 * rel['low']:+.1f}, {100 * rel['high']:+.1f}])"
    return text


def leaderboard_rows(summary: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The leaderboard, best aggregate IQM first: per policy the aggregates and the diverged episodes."""
    rows = []
    for p, agg in summary["aggregate"].items():
        div = sum(t["rows"][p]["diverged"] for t in summary["tasks"].values())
        n = sum(t["rows"][p]["n"] for t in summary["tasks"].values())
        rows.append({"policy": p, "all": agg["all"], "training": agg["training"], "held_out": agg["held_out"],
                     "diverged": div, "episodes": n})
    return sorted(rows, key=lambda r: -(r["all"]["iqm"] if r["all"] else -np.inf))


def markdown(summary: Mapping[str, Any], meta: Mapping[str, Any]) -> str:
    """``leaderboard.md``: the leaderboard, then one table per task."""
    tasks = summary["tasks"]
    held = [name for name, t in tasks.items() if t["held_out"]]
    lines = [f"# ROVTrack benchmark: {len(tasks)} tasks, {meta['n_policies']} policies", "",
             f"Generated by `{meta['command']}`; wall time {meta['wall_time_s']:.1f} s "
             f"({meta['workers']} worker(s), backend {meta['backend']}). Every policy ran the same episodes of a "
             "task (its test seeds).", "",
             "Score: per episode the improvement over M4 of the position RMSE over t ≥ t_ss, "
             "`1 - RMSE / RMSE_M4` clipped to [-1, 1] (diverged: -1); its interquartile mean across tasks and "
             "episodes with a stratified-bootstrap 95 % CI (`evaluate.metrics.rl_stats`). "
             + (f"Held-out family: `{held[0]}` (no training default uses it)." if held else ""), "",
             markdown_table(["rank", "policy", "IQM, all tasks", "IQM, training families",
                             "held-out family", "diverged"],
                            [[str(i + 1), r["policy"], _iqm(r["all"]), _iqm(r["training"]), _iqm(r["held_out"]),
                              f"{r['diverged']} / {r['episodes']}"] for i, r in enumerate(leaderboard_rows(summary))])]
    head = ["policy", "diverged", "score vs M4", *(c[3] for c in COLUMNS)]
    for name, t in tasks.items():
        seeds = t["seeds"]
        lines += ["", f"## {name}{' (held out)' if t['held_out'] else ''}", "",
                  f"Scenario `{t['scenario']}`, {len(seeds)} episodes (seeds {seeds[0]}..{seeds[-1]}). Mean over "
                  "episodes; in brackets the paired per-episode difference against M4 (relative, 95 % CI).", ""]
        table = []
        for p, row in t["rows"].items():
            vs = row["vs_m4"]
            table.append([p, f"{row['diverged']} / {row['n']}", _pct(row["score"]) if vs else "0 (base)",
                          *(_fmt(row["mean"][c[0]], vs[c[0]] if vs else None) for c in COLUMNS)])
        lines.append(markdown_table(head, table))
    return "\n".join(lines) + "\n"


def csv_rows(summary: Mapping[str, Any]) -> tuple[list[dict[str, Any]], list[str]]:
    """One row per (task, policy) and one aggregate row per policy (task ``*all*``, ``*training*``, ``*held-out*``)."""
    fields = ["task", "policy", "held_out", "episodes", "diverged", "score", "score_low", "score_high",
              *(c[0] for c in COLUMNS)]
    rows = []
    for name, t in summary["tasks"].items():
        for p, row in t["rows"].items():
            rows.append({"task": name, "policy": p, "held_out": t["held_out"], "episodes": row["n"],
                         "diverged": row["diverged"], "score": row["score"]["value"],
                         "score_low": row["score"]["low"], "score_high": row["score"]["high"],
                         **{c[0]: row["mean"][c[0]] for c in COLUMNS}})
    for r in leaderboard_rows(summary):
        for which in ("all", "training", "held_out"):
            agg = r[which]
            if agg is not None:
                rows.append({"task": f"*{which}*", "policy": r["policy"], "score": agg["iqm"],
                             "score_low": agg["iqm_low"], "score_high": agg["iqm_high"],
                             "episodes": agg["n_runs"] * agg["n_tasks"]})
    return rows, fields


def figure(summary: Mapping[str, Any], path: Path) -> Path:
    """Per-task score bars (paired CI) and the aggregate IQM (bootstrap CI), one colour per policy."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    tasks = list(summary["tasks"])
    policies = list(summary["aggregate"])
    groups = [*tasks, "IQM, all tasks"]
    fig, ax = plt.subplots(figsize=(1.3 * len(groups) + 3, 4.2))
    width = 0.8 / len(policies)
    x = np.arange(len(groups))
    for k, p in enumerate(policies):
        vals, lows, highs = [], [], []
        for name in tasks:
            s = summary["tasks"][name]["rows"][p]["score"]
            vals.append(s["value"])
            lows.append(s["low"])
            highs.append(s["high"])
        agg = summary["aggregate"][p]["all"]
        vals.append(agg["iqm"])
        lows.append(agg["iqm_low"])
        highs.append(agg["iqm_high"])
        v, lo, hi = (100 * np.clip(np.asarray(a, dtype=float), -1.0, 1.0) for a in (vals, lows, highs))
        err = np.stack([np.nan_to_num(v - lo), np.nan_to_num(hi - v)])
        ax.bar(x + (k - (len(policies) - 1) / 2) * width, v, width, yerr=err, capsize=2, label=p, color=f"C{k}")
    ax.axhline(0.0, color="k", lw=0.8)
    held = {name for name, t in summary["tasks"].items() if t["held_out"]}
    ax.set_xticks(x, [f"{g}\n(held out)" if g in held else g for g in groups], fontsize=8)
    ax.set_ylabel("improvement over M4, position RMSE t ≥ t_ss (%)")
    ax.set_ylim(-105, 105)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=7, ncol=min(len(policies), 7), loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write(summary: Mapping[str, Any], out: Path, meta: Mapping[str, Any], config: Mapping[str, Any],
          figures: bool = True) -> None:
    """Everything of the module docstring into ``out`` (an empty directory)."""
    text = markdown(summary, meta)
    if figures:  # the figure right after the leaderboard, before the per-task tables
        head, sep, tasks = text.partition("\n## ")
        text = (f"{head.rstrip()}\n\n![per-task score against M4 with its 95 % CI, and the aggregate](benchmark.png)\n"
                f"{sep}{tasks}")
    (out / "leaderboard.md").write_text(text)
    rows, fields = csv_rows(summary)
    (out / "leaderboard.csv").write_text(csv_text(rows, fields))
    board = {"leaderboard": leaderboard_rows(summary), **summary}
    (out / "leaderboard.json").write_text(json.dumps(jsonable(_finite(board)), indent=1, allow_nan=False))
    if figures:
        figure(summary, out / "benchmark.png")
    (out / "config.json").write_text(json.dumps(jsonable(_finite(config)), indent=1, allow_nan=False))


def _finite(x: Any) -> Any:
    """``NaN``/``inf`` as ``None`` (JSON has no such numbers)."""
    if isinstance(x, Mapping):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None
    return x


# --------------------------------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m evaluate benchmark", description=__doc__.split("\n\n")[0])
    p.add_argument("--policies", nargs="+", default=list(DEFAULT_POLICIES),
                   help="policy specs as in 'python -m evaluate run' (M4 is always run: the scores pair with it)")
    p.add_argument("--tasks", nargs="+", default=None,
                   help="scenario names or references module:Name / file.py:Name (default: the suite's families)")
    p.add_argument("--seeds", nargs="+", type=seed_item, metavar="SEED",
                   help="seeds for every task, replacing the tasks' test seeds (0 3-5 7,9)")
    p.add_argument("--out", required=True, type=Path, help="results directory (refused if it exists)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing results directory")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: min(2, CPUs))")
    p.add_argument("--no-figures", action="store_true", help="skip benchmark.png")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--set", dest="sets", nargs="+", action="extend", metavar="FIELD=VALUE", default=[],
                   help="scenario field overrides applied to every task (e.g. duration=10)")
    add_backend_arguments(p)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    return run_checked(parser, lambda: _benchmark(args, ["python -m evaluate benchmark", *map(shlex.quote, argv)]),
                       (ValueError, TypeError, FileExistsError, RuntimeError))


def _benchmark(args: argparse.Namespace, command: list[str]) -> int:
    from evaluate.engine.ray_backend import run_specs

    prepare_out_dir(args.out, args.overwrite)
    sets = parse_sets(args.sets)
    tasks = resolve_tasks(args.tasks, seed_list(args.seeds), sets)
    policies = list(dict.fromkeys(args.policies))
    for t in tasks:  # every task's environment and every policy are built once before any simulation
        validate_runs([t.scenario], policies, dict(t.overrides))
    specs = benchmark_specs(tasks, policies)
    workers = max(1, args.workers if args.workers is not None else min(2, os.cpu_count() or 1))
    t0 = time.perf_counter()
    results = run_specs(specs, **backend_kwargs(args), workers=workers, progress=not args.no_progress,
                        desc="benchmark")
    wall = time.perf_counter() - t0
    summary = summarize(tasks, policies, results)
    meta = {"command": " ".join(command), "wall_time_s": wall, "workers": workers, "backend": args.backend,
            "n_policies": len(policies)}
    config = {**provenance(command), "tasks": [{"name": t.name, "scenario": t.scenario, "overrides": t.overrides,
                                                "seeds": list(t.seeds), "held_out": t.held_out} for t in tasks],
              "policies": policies, "policy_params": {f"{r.spec.variant_name}/{r.label}": r.policy for r in results},
              "scenario_overrides": sets, "scenarios": {t.name: r.scenario for t in tasks for r in results
                                                        if r.spec.variant_name == t.name},
              "score": {"column": SCORE, "base": BASE}, "wall_time_s": round(wall, 1), "workers": workers,
              "backend": args.backend}
    with results_directory(args.out, args.overwrite) as tmp:
        write(summary, tmp, meta, config, figures=not args.no_figures)
    print((args.out / "leaderboard.md").read_text().split("\n## ")[0])
    print(f"{len(results)} runs in {wall:.1f} s; leaderboard: {args.out / 'leaderboard.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
