"""The learned-baselines tables on the test seeds: ``python -m evaluate learned --out DIR`` (= ``make learned``).

Runs, on each task's ``test_seeds`` (never used for training, validation or selection; the same episodes for every
policy; default the suite's per-family tasks, :data:`rov_gym.suite.BENCHMARK_TASKS`, the held-out family included;
``--scenarios field`` for ``field``): M1-M4, the classical fixes ``M4:leakage=1``, ``M4`` with no adaptation on the
position DOFs and ``M4`` with leakage on the position DOFs only (``M4+RL``'s starting point), the shipped
``M4+RL``, ``M4+residual``, ``PPO`` and ``SAC``, and every shipped training seed of the learned ones. Writes into
``DIR`` (refused if it exists, unless ``--overwrite``):

* ``learned.md`` / ``learned.csv``: per task, and pooled over the training families when there are several, per
  policy: diverged episodes, mean position and attitude RMSE over the whole run, ``t >= Tc`` and ``t >= t_ss``,
  effort and chattering (the total variation of the requested wrench, summed over the DOFs), each with its paired
  per-episode difference against M4 (relative, 95 % Student-t CI over episodes) and,
  for the learned policies, against each classical fix; across training seeds, the IQM of the per-episode relative
  improvement over M4 with its stratified-bootstrap 95 % CI and the probability of improvement over M4
  (:mod:`evaluate.metrics.rl_stats`);
* ``episodes.json``: every per-episode figure; ``config.json``: policies, seeds, versions, git revision,
  command line, machine, wall time.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from evaluate.cli_common import prepare_out_dir, results_directory
from evaluate.engine.provenance import provenance
from evaluate.engine.runner import RunSpec
from evaluate.engine.tasks import run_many
from evaluate.metrics.rl_stats import aggregate_with_ci, probability_of_improvement
from evaluate.metrics.tracking import paired_difference_ci
from evaluate.output.tables import csv_text, markdown_table

#: The classical rows: the paper's four, sigma-modification, and M4 without adaptation on x, y, z (both one-line
#: changes of M4's options, the simplest classical fixes of its wind-up).
GAMMA_FIX = "M4:gamma=(0,0,0,1.6,1.6,1.6)"
#: Sigma-modification on x, y, z only: where ``M4+RL``'s training starts (``--start-leakage 1 1 1 0 0 0``).
LEAKAGE_XYZ = "M4:leakage=(1,1,1,0,0,0)"
CLASSICAL = ("M1", "M2", "M3", "M4", "M4:leakage=1", GAMMA_FIX, LEAKAGE_XYZ)
#: The from-scratch baseline the learners on M4 are measured against (at or below it with a fifth of its steps).
FROM_SCRATCH = "PPO"
#: What every learned row is also compared with, paired per episode: the classical fixes (the shipped residual's
#: base controller is the second, M4+RL's starting point the third: what a policy adds is its difference to them)
#: and the from-scratch baseline (its own row excepted).
REFERENCES = ("M4:leakage=1", GAMMA_FIX, LEAKAGE_XYZ, FROM_SCRATCH)
#: The pooled section's name (every training-family task's episodes together).
POOLED = "training families, pooled"
LEARNED = ("M4+RL", "M4+residual", "PPO", "SAC")
#: The learning-curve figure's default policies: the learner on M4 and the one from scratch (sample efficiency).
CURVES = ("M4+RL", "PPO", "SAC")
#: The learning-curve figure: validation metrics of every shipped training seed against RL steps, one panel each.
CURVE_METRICS = (("pos_rmse_tc", "position RMSE, t ≥ Tc (m)"), ("pos_rmse_ss", "position RMSE, t ≥ t_ss (m)"),
                 ("att_rmse_tc", "attitude RMSE, t ≥ Tc (rad)"), ("effort", "effort, applied (N² s)"))
#: (column key, metric key of evaluate.engine.runner, window role or None, label)
COLUMNS = (
    ("pos_whole", "rmse_position", "whole", "position RMSE, whole run (m)"),
    ("pos_tc", "rmse_position", "tc", "position RMSE, t ≥ Tc (m)"),
    ("pos_ss", "rmse_position", "ss", "position RMSE, t ≥ t_ss (m)"),
    ("att_whole", "rmse_attitude", "whole", "attitude RMSE, whole run (rad)"),
    ("att_tc", "rmse_attitude", "tc", "attitude RMSE, t ≥ Tc (rad)"),
    ("att_ss", "rmse_attitude", "ss", "attitude RMSE, t ≥ t_ss (rad)"),
    ("effort", "effort", None, "effort ∫‖τ‖² dt (N² s)"),
    ("chattering", "chattering_total", None, "chattering Σₖ ‖Δτₖ‖₁ (N, N·m)"),
)


def shipped_seeds(name: str) -> list[int]:
    """The training seeds shipped for a learned policy (``agents/pretrained/seeds``)."""
    from agents.residual import PRETRAINED_DIR, SHIPPED

    stem = SHIPPED[name].stem
    return sorted(int(p.stem.rsplit("seed", 1)[1]) for p in (PRETRAINED_DIR / "seeds").glob(f"{stem}_seed*.json"))


def shipped_learned() -> tuple[str, ...]:
    """The learned policies of :data:`LEARNED` that are shipped (``agents/pretrained``)."""
    from agents.residual import SHIPPED

    return tuple(name for name in LEARNED if SHIPPED[name].exists())


def validation_curves(name: str) -> list[dict[str, Any]]:
    """Each shipped training seed's validation record (``run.validation_curve`` of its ``.json``, written by
    ``train.ship``), as arrays, with the run's ``scenario``, ``conditions`` (``python -m train --conditions``, or
    None) and validation ``seeds``; seeds shipped without one are left out."""
    from agents.residual import PRETRAINED_DIR, SHIPPED

    stem = SHIPPED[name].stem
    out = []
    for seed in shipped_seeds(name):
        meta = json.loads((PRETRAINED_DIR / "seeds" / f"{stem}_seed{seed}.json").read_text())
        curve = meta.get("run", {}).get("validation_curve")
        if curve:
            out.append({"seed": seed, "scenario": meta.get("scenario", "field"), "conditions": meta.get("conditions"),
                        "validation_seeds": list(meta.get("run", {}).get("eval", {}).get("validation_seeds", [])),
                        **{k: np.asarray(v, dtype=float) for k, v in curve.items()}})
    return out


#: The runner's figure (metric, window role) behind each validation metric of :data:`CURVE_METRICS` (the training
#: callback's ``effort`` is the applied wrench's).
CURVE_SOURCES = {"pos_rmse_tc": ("rmse_position", "tc"), "pos_rmse_ss": ("rmse_position", "ss"),
                 "att_rmse_tc": ("rmse_attitude", "tc"), "effort": ("effort_applied", None)}


def base_on_validation(scenario: str, seeds: Sequence[int], workers: int = 1, duration: float | None = None,
                       conditions: str | None = None) -> dict[str, float]:
    """M4's mean of each :data:`CURVE_METRICS` on ``scenario``'s validation ``seeds`` (the episodes the training runs
    validate on; ``duration`` shortens them; ``conditions`` as the runs' ``--conditions``), through the evaluation
    runner: the level a curve must get below."""
    overrides: dict[str, Any] = {} if duration is None else {"duration": float(duration)}
    if conditions is not None:
        overrides["conditions"] = conditions
    (result,) = run_many([RunSpec(scenario, "M4", seeds=list(seeds), label="M4", decimate=100, overrides=overrides,
                                  experiment="learned-validation")], workers=workers, progress=False, desc="M4")
    out = {}
    for metric, (key, role) in CURVE_SOURCES.items():
        values = np.asarray(result.metrics[key], dtype=float) if role is None else result.windowed(key, role)
        out[metric] = float(np.mean(values))
    return out


def plot_learning_curves(names: Sequence[str], out_png: Path, workers: int = 1) -> Path | None:
    """One figure, one panel per :data:`CURVE_METRICS`: every shipped training seed of ``names`` trained on the same
    scenario and conditions as the first of them against RL steps (its validation seeds), M4's value on those seeds
    dashed (:func:`base_on_validation`)."""
    curves = {name: validation_curves(name) for name in names}
    curves = {k: v for k, v in curves.items() if v}
    if not curves:
        return None
    def group(run: dict[str, Any]) -> tuple[Any, ...]:
        return run["scenario"], run["conditions"], run["validation_seeds"]

    scenario, conditions, seeds = group(next(iter(curves.values()))[0])
    curves = {k: [r for r in v if group(r) == (scenario, conditions, seeds)] for k, v in curves.items()}
    curves = {k: v for k, v in curves.items() if v}
    m4_value = base_on_validation(scenario, seeds, workers, conditions=conditions) if seeds else {}
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(CURVE_METRICS), figsize=(4.3 * len(CURVE_METRICS), 3.6))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    drawn: set[str] = set()
    for c, (name, runs) in enumerate(curves.items()):
        for k, run in enumerate(runs):
            steps = run["timesteps"]
            for ax, (metric, _) in zip(axes, CURVE_METRICS, strict=True):
                if metric in run and np.any(np.isfinite(run[metric]) & (run[metric] > 0)):
                    drawn.add(metric)
                    ax.plot(steps, run[metric], "o-", ms=2.5, lw=1, color=colours[c % len(colours)],
                            label=f"{name} ({len(runs)} seeds)" if k == 0 else None)
    for ax, (metric, label) in zip(axes, CURVE_METRICS, strict=True):
        if metric in m4_value:
            ax.axhline(m4_value[metric], color="k", ls="--", lw=1, label="M4")
        ax.set_xscale("symlog", linthresh=1e5)
        ax.set_xlim(left=0.0)
        if metric in drawn:
            ax.set_yscale("log")
        ax.set_xlabel("RL steps")
        ax.set_title(label, fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    under = "" if conditions is None else f" under `{conditions}`"
    fig.suptitle(f"Validation learning curves on `{scenario}`{under} ({len(seeds)} validation seeds, every shipped "
                 "training seed)", fontsize=10)
    fig.tight_layout()
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return out_png


def per_episode(result: Any) -> dict[str, np.ndarray]:
    """The table's per-episode columns of one :class:`~evaluate.engine.runner.RunResult` (NaN where diverged)."""
    out = {"diverged": np.asarray(result.metrics["diverged"], dtype=bool)}
    for key, metric, role, _ in COLUMNS:
        out[key] = (np.asarray(result.metrics[metric], dtype=float) if role is None
                    else result.windowed(metric, role))
    return out


def compare(base: dict[str, np.ndarray], other: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """Paired relative difference ``other / base - 1`` per column, over the episodes where neither diverged."""
    ok = ~(base["diverged"] | other["diverged"])
    out: dict[str, dict[str, float]] = {}
    for key, *_ in COLUMNS:
        a, b = base[key][ok], other[key][ok]
        if len(a) < 2:
            out[key] = {"relative": float("nan"), "low": float("nan"), "high": float("nan"), "n": int(len(a))}
            continue
        ci = paired_difference_ci(a, b)
        out[key] = {"relative": float(ci["relative"]), "low": float(ci["relative_low"]),
                    "high": float(ci["relative_high"]), "n": int(ci["n"])}
    return out


def across_seeds(base: dict[str, np.ndarray], runs: Sequence[dict[str, np.ndarray]]) -> dict[str, Any]:
    """IQM (stratified-bootstrap 95 % CI) of the per-episode relative improvement over ``base`` and the probability
    of improvement over ``base`` per column, across training seeds (tasks = test episodes where none diverged)."""
    ok = ~base["diverged"]
    for r in runs:
        ok &= ~r["diverged"]
    out: dict[str, Any] = {"n_runs": len(runs), "n_tasks": int(ok.sum())}
    if len(runs) == 0 or ok.sum() < 2:
        return out
    for key, *_ in COLUMNS:
        b = base[key][ok]
        x = np.stack([r[key][ok] for r in runs])
        out[key] = {"improvement": aggregate_with_ci((b - x) / b),
                    "prob_improvement": probability_of_improvement(-x, -b[None])}
    return out


def _fmt(v: float, rel: dict[str, float] | None = None) -> str:
    text = f"{v:.4g}"
    if rel is not None and np.isfinite(rel["relative"]):
        text += f" ({100 * rel['relative']:+.1f} % [{100 * rel['low']:+.1f}, {100 * rel['high']:+.1f}])"
    return text


def section_lines(title: str, rows: dict[str, dict[str, Any]], seeds_stats: dict[str, dict[str, Any]]
                  ) -> tuple[list[str], list[dict[str, str]]]:
    """One task's markdown section and its CSV rows, from the per-policy summaries (:func:`summarize`)."""
    head = ["policy", "diverged"] + [c[3] for c in COLUMNS]
    rel_fields = [f"{c[0]}_rel{s}" for c in COLUMNS for s in ("", "_low", "_high")]
    table, csv_rows = [], []
    for label, row in rows.items():
        cells = [label, f"{row['diverged']} / {row['n']}"]
        cells += [_fmt(row["mean"][c[0]], None if label == "M4" else row["vs_m4"][c[0]]) for c in COLUMNS]
        table.append(cells)
        rel = [row["vs_m4"][c[0]].get(k, float("nan")) if label != "M4" else 0.0
               for c in COLUMNS for k in ("relative", "low", "high")]
        csv_rows.append({"task": title, "policy": label, "diverged": str(row["diverged"]),
                         **{c[0]: f"{row['mean'][c[0]]:.6g}" for c in COLUMNS},
                         **{f: f"{v:.6g}" for f, v in zip(rel_fields, rel, strict=True)}})
    lines = [f"## {title}", "", markdown_table(head, table)]
    for ref in REFERENCES:
        learned = [lab for lab in rows if lab in LEARNED and ref in rows[lab].get("vs", {})]
        if not learned:
            continue
        lines += ["", f"Learned policies against `{ref}` (paired per episode, relative, 95 % CI):", ""]
        ref_rows = []
        for lab in learned:
            rel = rows[lab]["vs"][ref]
            ref_rows.append([lab] + [f"{100 * rel[c[0]]['relative']:+.1f} % [{100 * rel[c[0]]['low']:+.1f}, "
                                     f"{100 * rel[c[0]]['high']:+.1f}]" for c in COLUMNS])
        lines.append(markdown_table(["policy", *(c[3] for c in COLUMNS)], ref_rows))
    if seeds_stats:
        lines += ["", "Across training seeds: per test episode the relative improvement over M4 `(M4 - policy) / M4` "
                  "(positive: better), its interquartile mean over all (training seed, episode) pairs with a "
                  "stratified-bootstrap 95 % CI, and the probability that a training seed's policy beats M4 on an "
                  "episode, with its 95 % CI:", ""]
        seed_rows = []
        for label, st in seeds_stats.items():
            cells = [label, str(st["n_runs"])]
            for c in COLUMNS:
                s = st.get(c[0])
                if s is None:
                    cells.append("–")
                    continue
                im, pi = s["improvement"], s["prob_improvement"]
                cells.append(f"IQM {100 * im['iqm']:+.1f} % [{100 * im['iqm_low']:+.1f}, {100 * im['iqm_high']:+.1f}]"
                             f"; P(better) {pi['value']:.2f} [{pi['low']:.2f}, {pi['high']:.2f}]")
            seed_rows.append(cells)
        lines.append(markdown_table(["policy", "training seeds", *(c[3] for c in COLUMNS)], seed_rows))
        mean_rows = [[f"{label}:seed={k}", *(f"{m[c[0]]:.4g}" for c in COLUMNS)]
                     for label, st in seeds_stats.items() for k, m in st.get("seed_means", {}).items()]
        if mean_rows:
            lines += ["", "Each training seed's policy: mean over the test episodes (the seeds' spread beside the "
                      "differences between policies):", "",
                      markdown_table(["policy", *(c[3] for c in COLUMNS)], mean_rows)]
    return lines + [""], csv_rows


def write_tables(sections: dict[str, tuple[dict[str, Any], dict[str, Any]]], out: Path, meta: dict[str, Any]) -> None:
    """``learned.md`` and ``learned.csv``: one section per task (:func:`section_lines`)."""
    lines = [f"# Learned baselines on {meta['tasks']}", "",
             "Mean over each task's test episodes; in brackets the paired per-episode difference against M4 "
             "(relative, 95 % CI over episodes). Windows: whole run, t ≥ Tc = {tc:g} s, t ≥ t_ss = {tss:g} s. "
             "Test seeds: {seeds}.".format(**meta), ""]
    csv_rows: list[dict[str, str]] = []
    for title, (rows, seeds_stats) in sections.items():
        sec, rows_csv = section_lines(title, rows, seeds_stats)
        lines += sec
        csv_rows += rows_csv
    lines += [f"Wall time {meta['wall_time_s']:.0f} s ({meta['command']})."]
    (out / "learned.md").write_text("\n".join(lines) + "\n")
    rel_fields = [f"{c[0]}_rel{s}" for c in COLUMNS for s in ("", "_low", "_high")]
    (out / "learned.csv").write_text(csv_text(csv_rows, ["task", "policy", "diverged", *(c[0] for c in COLUMNS),
                                                         *rel_fields]))


def summarize(eps: dict[str, dict[str, np.ndarray]], policies: Sequence[str], seed_runs: dict[str, list[int]]
              ) -> tuple[dict[str, Any], dict[str, Any]]:
    """One task's per-policy summaries (means, paired differences against M4 and the classical fixes) and the
    across-training-seed statistics, from its per-episode columns ``eps`` (label -> :func:`per_episode`)."""
    if "M4" not in eps:
        raise SystemExit("the table compares against M4: keep it in --policies")
    base = eps["M4"]
    rows = {lab: {"n": len(eps[lab]["diverged"]), "diverged": int(eps[lab]["diverged"].sum()),
                  "mean": {c[0]: float(np.nanmean(eps[lab][c[0]])) for c in COLUMNS},
                  "vs_m4": compare(base, eps[lab]),
                  "vs": {ref: compare(eps[ref], eps[lab]) for ref in REFERENCES
                         if ref in eps and lab in LEARNED and lab != ref}}
            for lab in policies}
    seeds_stats = {}
    for n, ks in seed_runs.items():
        if ks:
            runs = {k: eps[f"{n}:seed={k}"] for k in ks}
            seeds_stats[n] = {**across_seeds(base, list(runs.values())),
                              "seed_means": {k: {c[0]: float(np.nanmean(r[c[0]])) for c in COLUMNS}
                                             for k, r in runs.items()}}
    return rows, seeds_stats


def pooled(per_task: Sequence[dict[str, dict[str, np.ndarray]]]) -> dict[str, dict[str, np.ndarray]]:
    """The per-episode columns of several tasks concatenated, label by label (the same labels in each)."""
    return {lab: {k: np.concatenate([t[lab][k] for t in per_task]) for k in per_task[0][lab]} for lab in per_task[0]}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m evaluate learned", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, help="output directory (refused if it exists, unless --overwrite)")
    p.add_argument("--overwrite", action="store_true")
    p.add_argument("--scenarios", nargs="+", default=None, metavar="TASK",
                   help="the tasks (scenario names; default the suite's per-family tasks, held-out one included)")
    p.add_argument("--episodes", type=int, default=None, help="first N test seeds of each task (default all)")
    p.add_argument("--workers", type=int, default=None, help="processes (default min(2, CPUs))")
    p.add_argument("--policies", nargs="+", default=None, help="override the policy list")
    p.add_argument("--no-seeds", action="store_true", help="skip the per-training-seed runs")
    p.add_argument("--seeds-of", nargs="+", default=None, metavar="POLICY",
                   help="run the shipped training seeds of these learned policies only (default: all of them)")
    p.add_argument("--curves", nargs="+", default=list(CURVES), metavar="POLICY",
                   help="the learned policies in the learning-curve figure (those trained on the first one's "
                        f"scenario; default {' '.join(CURVES)})")
    p.add_argument("--no-progress", action="store_true")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    import os

    from rov_gym import get_scenario
    from rov_gym.suite import BENCHMARK_TASKS, HELD_OUT_TASK

    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    out = Path(args.out)
    prepare_out_dir(out, args.overwrite)
    tasks = list(args.scenarios or BENCHMARK_TASKS)
    scenarios = {name: get_scenario(name) for name in tasks}
    seeds = {name: list(sc.test_seeds[:args.episodes] if args.episodes else sc.test_seeds)
             for name, sc in scenarios.items()}
    policies = list(args.policies or (*CLASSICAL, *shipped_learned()))
    seed_runs = {} if args.no_seeds else {name: shipped_seeds(name) for name in LEARNED if name in policies
                                          and (args.seeds_of is None or name in args.seeds_of)}
    labels = policies + [f"{n}:seed={k}" for n, ks in seed_runs.items() for k in ks]
    specs = [RunSpec(task, lab, seeds=seeds[task], label=lab, decimate=100, experiment="learned", variant=task)
             for task in tasks for lab in labels]
    workers = max(1, args.workers if args.workers is not None else min(2, os.cpu_count() or 1))
    t0 = time.perf_counter()
    results = run_many(specs, workers=workers, progress=not args.no_progress, desc="learned")
    wall = time.perf_counter() - t0
    eps = {task: {} for task in tasks}
    for spec, r in zip(specs, results, strict=True):
        eps[spec.scenario][spec.label] = per_episode(r)
    sections = {(f"`{task}` (held out)" if task == HELD_OUT_TASK else f"`{task}`"): summarize(eps[task], policies,
                                                                                              seed_runs)
                for task in tasks}
    training = [task for task in tasks if task in BENCHMARK_TASKS and task != HELD_OUT_TASK]
    if len(training) > 1:
        sections[POOLED] = summarize(pooled([eps[t] for t in training]), policies, seed_runs)
    command = "python -m evaluate learned " + " ".join(shlex.quote(a) for a in argv)
    first = scenarios[tasks[0]]
    meta = {"tasks": ", ".join(f"`{t}`" for t in tasks), "tc": first.tc, "tss": first.t_ss,
            "seeds": "; ".join(f"`{t}` {s[0]}..{s[-1]} ({len(s)})" for t, s in seeds.items()),
            "wall_time_s": wall, "command": command}
    config = {"scenarios": tasks, "seeds": seeds, "policies": labels,
              "summary": {t: sec[0] for t, sec in sections.items()},
              "across_seeds": {t: sec[1] for t, sec in sections.items()},
              **provenance(["python -m evaluate learned", *argv]), "wall_time_s": round(wall, 1),
              "policy_params": {spec.label: r.policy for spec, r in zip(specs, results, strict=True)
                                if spec.scenario == tasks[0]}}
    with results_directory(out, args.overwrite) as tmp:
        write_tables(sections, tmp, meta)
        (tmp / "episodes.json").write_text(json.dumps(
            {task: {lab: {k: [None if not np.isfinite(v) else float(v) for v in np.asarray(a, dtype=float)]
                          for k, a in e.items()} for lab, e in by_label.items()} for task, by_label in eps.items()},
            indent=0))
        (tmp / "config.json").write_text(json.dumps(config, indent=1, default=str))
        add_learning_curves(tmp, [n for n in args.curves if n in policies], workers)
    print((out / "learned.md").read_text())
    return 0


def add_learning_curves(out: Path, learned: Sequence[str], workers: int = 1) -> None:
    """``out/figures/learned_learning_curves.png`` (validation curves of the shipped policies against RL steps) and
    its section in ``out/learned.md``; ``python -m evaluate docs learned=OUT`` publishes both."""
    figure = plot_learning_curves(learned, out / "figures" / "learned_learning_curves.png", workers)
    if figure is not None:
        with (out / "learned.md").open("a") as f:
            f.write("\n## Validation learning curves\n\n![validation learning curves of the shipped learned "
                    "policies, every training seed](figures/learned_learning_curves.png)\n")


if __name__ == "__main__":
    raise SystemExit(main())
