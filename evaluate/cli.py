"""Command line: ``python -m evaluate`` / ``rovtrack-evaluate``.

Subcommands (``run`` is the default when none is given)::

    python -m evaluate --scenario paper-example-2 --policies M1 M2 M3 M4 --seeds 0 --out results/x
    python -m evaluate run --scenario field --policies M4 "M4:gamma=2" my_pkg.ctrl:MyController \\
        --seeds 100000-100009 --set tc=7 --out results/field --latex
    python -m evaluate paper --out results/paper [--overwrite]
    python -m evaluate list
    python -m evaluate robustness|learned|compare|ablation|benchmark ...   # the studies (evaluate.studies)
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from agents.registry import policy_names
from evaluate.cli_common import (
    BAD_INPUT,
    add_backend_arguments,
    integer_type,
    parse_sets,
    prepare_out_dir,
    real_type,
    results_directory,
    run_checked,
    seed_item,
    seed_list,
    validate_runs,
)

#: The studies with their own command line: ``python -m evaluate <name> -h``.
STUDIES = {
    "learned": ("evaluate.studies.learned", "the learned-baselines tables on the suite's test seeds"),
    "robustness": ("evaluate.studies.robustness", "Monte Carlo on field and M4 under current and parameter error"),
    "compare": ("evaluate.studies.compare", "a learned policy against its base on identical held-out episodes"),
    "ablation": ("evaluate.studies.ablation", "why the residual on M4 is hard: M4's terms removed one by one"),
    "benchmark": ("evaluate.studies.benchmark", "policies across the reference suite's tasks: a leaderboard"),
    "ocean": ("evaluate.studies.ocean", "M1-M4 and the learned policies on each ocean tier, one episode per tier"),
    # not a study, but a command with its own options too: the docs' Results pages from studies' outputs
    "docs": ("evaluate.output.docs_pages", "write docs/results/NAME.md from the output directory of a command"),
}
SUBCOMMANDS = ("run", "paper", "list", *STUDIES)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, type=Path, help="results directory (refused if it exists)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing results directory")
    p.add_argument("--latex", action="store_true", help="also write tables.tex (booktabs)")
    p.add_argument("--set", dest="sets", nargs="+", action="extend", metavar="FIELD=VALUE", default=[],
                   help="scenario field overrides applied to every scenario (e.g. tc=7 duration=20)")
    p.add_argument("--seeds", nargs="+", type=seed_item, metavar="SEED",
                   help="seeds (>= 0) or inclusive ranges (0 3-5 7,9); one episode per seed")
    p.add_argument("--decimate", type=integer_type(1), default=None,
                   help="store every N-th sample of the time series (default: 100 Hz); metrics use every sample")
    p.add_argument("--workers", type=integer_type(1), default=None,
                   help="worker processes (default: min(2, CPUs)); 1 runs everything in this process")
    p.add_argument("--band-rel", type=real_type(0.0), default=0.02,
                   help="convergence band, relative to |e(0)| (0.02)")
    p.add_argument("--band-abs", type=real_type(0.0), default=1e-3, help="convergence band floor (1e-3 m or rad)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-share", action="store_true",
                   help="one policy instance per run (default: runs whose environments present the same controller "
                        "parameters share one instance, stepped in lockstep; results are identical)")
    add_backend_arguments(p)  # --backend {local,ray} --ray-address --batch-size --max-retries


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m evaluate", description=(
        "Evaluate policies on ROVTrack scenarios over seeds (identical episodes for every policy) and write "
        "tables, time series, figures and a report. 'run' is the default subcommand."))
    sub = parser.add_subparsers(dest="command")
    run_p = sub.add_parser("run", help="policies x scenarios over seeds")
    run_p.add_argument("--scenario", "--scenarios", dest="scenarios", nargs="+", default=["paper-example-2"],
                       help="scenario names (python -m evaluate list)")
    run_p.add_argument("--policies", nargs="+", default=["M1", "M2", "M3", "M4"],
                       help="M1..M4 (with overrides, e.g. M4:gamma=2,tc=7), a saved SB3 model (.zip, directory or "
                            "rl_zoo3 run directory; DIR:which=best, ZIP:stats=FILE|none), "
                            "or module:Class / file.py:Class")
    run_p.add_argument("--t-ss", type=real_type(0.0), default=None,
                       help="steady-state window start, s >= 0 (default: scenario's)")
    _common(run_p)
    paper_p = sub.add_parser("paper", help="the paper reproduction: Examples 1 and 2 with variants, report.md")
    paper_p.add_argument("--no-beyond", action="store_true",
                         help="skip the beyond-the-paper variant (M4 with restoring forces in its nominal model)")
    _common(paper_p)
    sub.add_parser("list", help="list scenarios, named policies and vehicles")
    for name, (_, text) in STUDIES.items():
        sub.add_parser(name, help=f"{text} (python -m evaluate {name} -h)", add_help=False)
    return parser


def _workers(n: int | None) -> int:
    return max(1, n if n is not None else min(2, os.cpu_count() or 1))


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or (argv[0] not in SUBCOMMANDS and argv[0] not in ("-h", "--help")):
        argv = ["run", *argv]
    if argv[0] in STUDIES:  # a study with its own options
        import importlib

        return importlib.import_module(STUDIES[argv[0]][0]).main(argv[1:])
    parser = build_parser()
    args = parser.parse_args(argv)
    command = ["python -m evaluate", *(shlex.quote(a) for a in argv)]
    # bad input (named by the checks) and failed runs: one line, exit status 2
    return run_checked(parser, lambda: _list() if args.command == "list" else _evaluate(args, command),
                       (*BAD_INPUT, RuntimeError))


def _list() -> int:
    from rov_gym import available_scenarios, available_vehicles, get_scenario

    print("scenarios:")
    for name in available_scenarios():
        print(f"  {name:18s} {get_scenario(name).description}")
    from agents.classical import CONTROLLERS
    from agents.registry import VARIANTS
    from agents.residual import SHIPPED

    print("named policies: " + ", ".join(policy_names()))
    print("  controllers: " + ", ".join(CONTROLLERS) + "  (overrides: M4:gamma=2,tc=7; variants: "
          + ", ".join(VARIANTS) + ")")
    print("  shipped learned: " + ", ".join(SHIPPED) + "  (options: PPO:seed=1, PPO:path=<run dir or .json>)")
    print("vehicles: " + ", ".join(available_vehicles()))
    print("other policies: a saved SB3 model (.zip, a directory holding one, or an rl_zoo3 run directory; "
          "options DIR:which=best|final, ZIP:stats=FILE|none), module:Class, file.py:Class")
    return 0


def _evaluate(args: argparse.Namespace, command: list[str]) -> int:
    from evaluate.engine.runner import RunSpec
    from evaluate.engine.tasks import run_many
    from evaluate.output.writer import write_outputs

    prepare_out_dir(args.out, args.overwrite)  # fail before simulating
    sets = parse_sets(args.sets)
    seeds = seed_list(args.seeds)
    write = write_outputs
    if args.command == "paper":
        from evaluate.studies.paper import EX1_SCENARIO, EX2_SCENARIO, paper_specs
        from evaluate.studies.paper_report import write_paper_outputs as write

        validate_runs([EX2_SCENARIO, EX1_SCENARIO], ["M4"], sets)
        specs = paper_specs(seeds=seeds or (0,), decimate=args.decimate, beyond=not args.no_beyond,
                            overrides=sets, rel_band=args.band_rel, abs_band=args.band_abs)
    else:
        from rov_gym import get_scenario

        validate_runs(args.scenarios, args.policies, sets)
        specs = []
        for sc in args.scenarios:
            scenario = get_scenario(sc, **sets)
            sc_seeds = seeds or list(scenario.test_seeds) or [0]
            for pol in args.policies:
                specs.append(RunSpec(sc, pol, seeds=sc_seeds, overrides=sets, variant=sc, experiment="run",
                                     decimate=args.decimate, rel_band=args.band_rel, abs_band=args.band_abs,
                                     t_ss=args.t_ss))
        labels = [s.key for s in specs]
        dup = sorted({k for k in labels if labels.count(k) > 1})
        if dup:
            raise ValueError(f"the same policy is given twice for a scenario: {dup}")
    t0 = time.perf_counter()
    if args.backend == "ray":
        from evaluate.engine.ray_backend import run_many_ray

        results = run_many_ray(specs, address=args.ray_address, batch_size=args.batch_size,
                               max_retries=args.max_retries, progress=not args.no_progress, share=not args.no_share)
    else:
        results = run_many(specs, workers=_workers(args.workers), progress=not args.no_progress,
                           share=not args.no_share)
    t_sim = time.perf_counter() - t0
    with results_directory(args.out, args.overwrite) as tmp:  # moved into place only when complete
        write(results, tmp, command=command, latex=args.latex, figures=not args.no_figures, wall_time=t_sim,
              extra_config={"subcommand": args.command, "seeds": seeds, "scenario_overrides": sets,
                            "workers": _workers(args.workers), "backend": args.backend})
    total = time.perf_counter() - t0
    steps = sum(r.steps for r in results)
    print(f"{len(results)} runs, {steps:,} control steps in {t_sim:.1f} s (+{total - t_sim:.1f} s for outputs); "
          f"report: {args.out / 'report.md'}")
    return 0
