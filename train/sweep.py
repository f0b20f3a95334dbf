"""``python -m train.sweep``: several seeds x a small hyper-parameter grid of the residual policy, on Ray Tune.

Example::

    python -m train.sweep --algo ppo --seeds 0 1 --grid learning_rate=3e-4,1e-4 --steps 200000 --out runs/sweep \\
        [--select-episodes 100] [--which best] [-- --n-envs 16 --hp n_epochs=5]

Every trial is one ``python -m train`` run (:func:`train.cli.run`, same defaults, same outputs) with its seed
and grid point, in ``OUT/trials/<seed..._key=value...>/`` (``config.json``, ``model.zip``, ``best/``,
``eval_metrics.csv``, ``learning_curve.png``, exported actors), plus ``trial.json`` (seed, grid point, the train
command line) and ``selection.json``. After training, the trial's policy (``--which best``: the EvalCallback's best
model, falling back to the final one; or ``final``) is evaluated with :mod:`evaluate` on the scenario's held-out
``eval_seeds`` (the first ``--select-episodes``, default all 100 of ``field``: 100000..100099; never the
``train_seeds``) and the trial reports its mean position RMSE over the whole run (``select_pos_rmse``) to Tune.

Outputs in ``OUT``: ``sweep.json`` (configuration, versions, git revision, every trial's figures, the best trial
and the best grid point), ``trials.csv``, ``best.json``, ``best`` (a symlink to the best trial's directory),
``learning_curves.png`` (evaluation RMSE against steps, all trials) and ``tune/`` (Ray Tune's experiment
directory). The *best trial* has the lowest ``select_pos_rmse``; the *best grid point* the lowest mean over seeds.
M4 alone on the same episodes is reported beside them (``m4_pos_rmse``).

A killed sweep (``SIGKILL`` of the driver, a lost machine) resumes with the same command plus ``--resume``: Ray
Tune restores the experiment from ``tune/`` (``Tuner.restore(..., resume_unfinished=True, resume_errored=True)``),
finished trials are kept, and every unfinished or errored trial runs again, resuming its training run from that
run's newest checkpoint (``python -m train --resume``). A trial counts as finished in ``sweep.json`` only with
its metric reported and its training run complete (``COMPLETE.json``); the others are listed in
``unfinished_trials`` (status ``incomplete``, exit status 1, the resume command printed).

Grid keys: any hyper-parameter of :data:`train.algos.DEFAULTS` (passed as ``--hp key=value``) or any option of
``python -m train`` by its name (``authority``, ``hold``, ``reward_scale``, ``n_envs``, ...). Values are Python
literals separated by commas outside brackets (``net_arch={'pi':[64],'vf':[64]},{'pi':[128],'vf':[128]}``).
Arguments after ``--`` (or unknown ones) go to every trial's ``python -m train`` unchanged.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import re
import shlex
import shutil
import signal
import sys
import time
from pathlib import Path
from typing import Any

from agents.training_run import training_run_state
from evaluate.cli_common import OutputExistsError, integer_type, prepare_out_dir, real_type, scenario_type
from train import ALGORITHM_NAMES
from train.rundir import write_csv_rows, write_json

#: ``python -m train`` options the sweep sets itself.
RESERVED = ("--algo", "--steps", "--out", "--seed", "--resume")
METRIC = "select_pos_rmse"


# --------------------------------------------------------------------------------------------------
# grid
# --------------------------------------------------------------------------------------------------
def parse_grid(items: list[str]) -> dict[str, list[Any]]:
    """``["learning_rate=3e-4,1e-4", "hold=5"] -> {"learning_rate": [3e-4, 1e-4], "hold": [5]}``."""
    from evaluate.engine.policies import parse_value, split_top_level

    grid: dict[str, list[Any]] = {}
    for item in items:
        key, eq, values = item.partition("=")
        key = key.strip().replace("-", "_")
        if not eq or not key or not values.strip():
            raise ValueError(f"bad --grid {item!r}: expected key=value1,value2,...")
        if key in grid:
            raise ValueError(f"grid key {key!r} given twice")
        grid[key] = [parse_value(v) for v in split_top_level(values)]
    return grid


def _train_options() -> dict[str, argparse.Action]:
    from train.cli import build_parser

    return {a.dest: a for a in build_parser()._actions if a.option_strings}


def grid_args(algo: str, params: dict[str, Any]) -> list[str]:
    """``python -m train`` arguments setting a grid point."""
    from train.algos import DEFAULTS

    options = _train_options()
    out: list[str] = []
    for k, v in params.items():
        if k in DEFAULTS[algo]:
            out += ["--hp", f"{k}={json.dumps(v)}"]
        elif k in options and options[k].option_strings[0] not in RESERVED:
            opt = options[k].option_strings[0]
            if options[k].nargs in ("+", "*"):
                out += [opt, *(str(x) for x in (v if isinstance(v, (list, tuple)) else [v]))]
            elif isinstance(options[k], argparse._StoreTrueAction):
                out += [opt] if v else []
            else:
                out += [opt, str(v)]
        else:
            raise ValueError(f"unknown grid key {k!r}: not a {algo} hyper-parameter ({sorted(DEFAULTS[algo])}) nor "
                             f"a python -m train option ({sorted(set(options) - {'help'})})")
    return out


def trial_name(seed: int, params: dict[str, Any]) -> str:
    parts = [f"seed{seed}"] + [f"{k}={json.dumps(v, separators=(',', ':'))}" for k, v in params.items()]
    return re.sub(r"[^A-Za-z0-9_.=+-]+", "", "_".join(parts))[:120]


def grid_points(grid: dict[str, list[Any]]) -> list[dict[str, Any]]:
    keys = list(grid)
    return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(grid[k] for k in keys))] or [{}]


# --------------------------------------------------------------------------------------------------
# one trial (runs in a Ray worker)
# --------------------------------------------------------------------------------------------------
def select_metrics(policy_json: Path, scenario: str, seeds: list[int], duration: float | None) -> dict[str, Any]:
    """Mean position RMSE (whole run and steady state) of an exported residual policy on ``seeds``."""
    import numpy as np

    from evaluate.engine.runner import RunSpec, run

    over = {} if duration is None else {"duration": float(duration)}
    res = run(RunSpec(scenario, {"name": "agents.residual:ResidualPolicy", "path": str(policy_json),
                                 "label": "M4+residual"}, seeds=seeds, overrides=over, experiment="select",
                      decimate=10**6))
    return _summary(res, np)


def _summary(res: Any, np: Any) -> dict[str, Any]:
    whole = res.windowed("rmse_position", "whole")
    ss_label = res.window_roles.get("ss", res.window_roles["whole"])
    ss = res.windowed("rmse_position", "ss")
    div = np.asarray(res.metrics["diverged"], dtype=bool)
    return {"pos_rmse": float(np.nanmean(whole)) if (~div).any() else float("inf"),
            "pos_rmse_std": float(np.nanstd(whole, ddof=1)) if (~div).sum() > 1 else 0.0,
            "pos_rmse_ss": float(np.nanmean(ss)) if (~div).any() else float("inf"),
            "ss_window": ss_label, "diverged": int(div.sum()), "n_episodes": int(div.size),
            "seeds": [int(s) for s in res.seeds]}


def run_trial(config: dict[str, Any], ctx: dict[str, Any]) -> dict[str, Any]:
    """Train one trial (or resume its unfinished training run) and evaluate it on the held-out seeds; returns (and
    reports to Tune) its metrics."""
    seed, params = int(config["seed"]), dict(config["params"])
    name = trial_name(seed, params)
    out = Path(ctx["out"]) / "trials" / name
    argv = ["--algo", ctx["algo"], "--steps", str(ctx["steps"]), "--out", str(out), "--seed", str(seed),
            *ctx["train_args"], *grid_args(ctx["algo"], params)]
    if "--no-progress" not in argv:
        argv.append("--no-progress")
    state = training_run_state(out)
    if state is None and out.exists():  # created, killed before its config.json: nothing to resume
        shutil.rmtree(out)
    if state is None or not state.complete:  # a trial of a killed sweep (or a retry) resumes its run
        _train_trial(name, out, [*argv, "--resume"] if state is not None else argv)
    cfg = json.loads((out / "config.json").read_text())
    which = ctx["which"]
    policy = out / f"policy_{which}.json"
    if which == "best" and not policy.exists():
        which, policy = "final", out / "policy_final.json"
    sel = select_metrics(policy, ctx["scenario"], ctx["select_seeds"], ctx["select_duration"])
    trial = {"name": name, "seed": seed, "params": params, "dir": str(out), "which": which, "policy": str(policy),
             "train_command": "python -m train " + " ".join(shlex.quote(a) for a in argv),
             "num_timesteps": int(cfg["num_timesteps"]), "train_wall_time_s": float(cfg["wall_time_s"])}
    write_json(out / "trial.json", trial)
    write_json(out / "selection.json", sel)
    metrics = {METRIC: sel["pos_rmse"], "select_pos_rmse_ss": sel["pos_rmse_ss"], "select_diverged": sel["diverged"],
               "num_timesteps": trial["num_timesteps"], "train_wall_time_s": trial["train_wall_time_s"],
               "trial_name": name, "trial_dir": str(out), "which": which}
    return metrics


def _train_trial(name: str, out: Path, argv: list[str]) -> None:
    """``python -m train ARGV`` in a subprocess (train's signal handling needs a main thread, and Tune runs
    trainables in a thread; a trial's torch and memory stay its own) that dies with its Ray worker, so that a
    killed worker never leaves a training process writing into the trial's run directory."""
    import subprocess

    out.parent.mkdir(parents=True, exist_ok=True)
    log = out.parent / f"{name}.train.log"
    with log.open("a") as f:
        proc = subprocess.run([sys.executable, "-m", "train", *argv], stdout=f, stderr=subprocess.STDOUT,
                              env={**os.environ, "PYTHONUNBUFFERED": "1", "PYTHONPATH": _python_path()}, check=False,
                              preexec_fn=_parent_death_signal())
    if proc.returncode != 0:
        tail = log.read_text()[-3000:]
        raise RuntimeError(f"trial {name}: python -m train exited with {proc.returncode}:\n{tail}")
    shutil.copyfile(log, out / "train.log")


def _python_path() -> str:
    """``PYTHONPATH`` for a trial's ``python -m train``: this project first (Tune runs a trial in its own working
    directory, where ``train`` is not importable from the current directory)."""
    root = str(Path(__file__).resolve().parents[1])
    return os.pathsep.join([root, *([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else [])])


def _parent_death_signal() -> Any:
    """A ``preexec_fn`` that makes the child receive SIGKILL when its parent dies (Linux
    ``prctl(PR_SET_PDEATHSIG)``, resolved here, before the fork); ``None`` elsewhere."""
    try:
        import ctypes

        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):  # not Linux: a killed worker's training process runs to its end
        return None
    return lambda: prctl(1, signal.SIGKILL)  # 1 = PR_SET_PDEATHSIG


def _tune_trainable(config: dict[str, Any], ctx: dict[str, Any]) -> None:
    from ray import tune

    tune.report(run_trial(config, ctx))


# --------------------------------------------------------------------------------------------------
# the sweep
# --------------------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m train.sweep", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", choices=ALGORITHM_NAMES, default="sac")
    p.add_argument("--seeds", type=integer_type(0), nargs="+", default=[0],
                   help="training seeds (one trial per seed and point)")
    p.add_argument("--grid", nargs="*", default=[], metavar="KEY=V1,V2", help="hyper-parameter grid (see above)")
    p.add_argument("--steps", type=integer_type(1), required=True, help="RL steps per trial")
    p.add_argument("--out", required=True, type=Path, help="sweep directory (refused if it exists)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing sweep directory")
    p.add_argument("--resume", action="store_true",
                   help="continue a killed sweep in --out (same options): Ray Tune restores the experiment, every "
                        "unfinished or errored trial runs again and resumes its training run from its checkpoint")
    p.add_argument("--scenario", type=scenario_type, default="field",
                   help="training and selection scenario (default field)")
    p.add_argument("--select-episodes", type=integer_type(1), default=None,
                   help="held-out eval seeds used for the selection (default: all of the scenario's eval_seeds)")
    p.add_argument("--select-duration", type=real_type(0.0, strict_minimum=True), default=None,
                   help="selection episode length (s; default the scenario's)")
    p.add_argument("--which", choices=("best", "final"), default="best",
                   help="model of a trial to select with: EvalCallback's best (default) or the final one")
    p.add_argument("--cpus-per-trial", type=real_type(0.0, strict_minimum=True), default=1.0)
    p.add_argument("--max-concurrent", type=integer_type(1), default=None,
                   help="trials at once (default: as CPUs allow)")
    p.add_argument("--max-failures", type=integer_type(0), default=1, help="retries of a failed trial (from scratch)")
    p.add_argument("--ray-address", default=None, help="Ray cluster (default: $RAY_ADDRESS or a new local one)")
    p.add_argument("--verbose", type=integer_type(0, 3), default=1, help="Ray Tune verbosity (0-3)")
    return p


def _versions() -> dict[str, Any]:
    from evaluate.engine.provenance import package_versions

    return package_versions(["torch", "stable_baselines3", "ray"])


def plot_curves(rows: list[dict[str, Any]], path: Path) -> Path | None:
    from train.callbacks import read_eval_csv

    curves = [(r["name"], read_eval_csv(Path(r["dir"]) / "eval_metrics.csv")) for r in rows if r.get("dir")]
    curves = [(n, c) for n, c in curves if c]
    if not curves:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for k, (name, c) in enumerate(curves):
        steps = [float(x["timesteps"]) for x in c]
        ax.plot(steps, [float(x["pos_rmse"]) for x in c], "o-", ms=3, color=f"C{k % 10}", label=name)
    ax.set_xlabel("training steps")
    ax.set_ylabel("eval position RMSE (m)")
    ax.set_title("learning curves of the sweep's trials (EvalCallback episodes)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def sweep(args: argparse.Namespace, train_args: list[str], argv: list[str]) -> dict[str, Any]:
    """Run the sweep (or, with ``--resume``, its unfinished trials); returns the summary written to
    ``sweep.json``."""
    grid, points, select_seeds, duration = _check_sweep(args, train_args)
    out = args.out.resolve()
    summary = (_resumed_summary(out, args, grid, train_args) if args.resume
               else _new_summary(out, args, grid, train_args, argv, select_seeds, duration))
    t0 = time.time()
    ctx = {"out": str(out), "algo": args.algo, "steps": int(args.steps), "train_args": list(train_args),
           "scenario": args.scenario, "select_seeds": select_seeds, "select_duration": args.select_duration,
           "which": args.which}
    results, cluster, m4_sel = _run_tune(args, out, ctx, points, select_seeds)
    rows, failed, unfinished = _collect_trials(results, out)
    summary.update({"status": _status(rows, failed, unfinished), "trials": rows, "failed_trials": failed,
                    "unfinished_trials": unfinished, "wall_time_s": round(float(summary.get("wall_time_s", 0.0))
                                                                          + time.time() - t0, 1),
                    "cluster": cluster, "m4_pos_rmse": m4_sel["pos_rmse"], "m4_pos_rmse_ss": m4_sel["pos_rmse_ss"]})
    if rows:
        _write_best(out, rows, summary, m4_sel)
    write_json(out / "sweep.json", summary)
    return summary


def _check_sweep(args: argparse.Namespace, train_args: list[str]
                 ) -> tuple[dict[str, list[Any]], list[dict[str, Any]], list[int], float]:
    """Refuse bad options before Ray starts: ``(grid, grid points, selection seeds, selection duration)``."""
    from rov_gym import get_scenario

    for a in train_args:
        if a.split("=")[0] in RESERVED:
            raise ValueError(f"{a.split('=')[0]} is set by the sweep; give it as a sweep option")
    grid = parse_grid(args.grid)
    points = grid_points(grid)
    for pt in points:
        grid_args(args.algo, pt)  # fail on unknown keys before starting Ray
    sc = get_scenario(args.scenario)
    if not sc.eval_seeds:
        raise ValueError(f"scenario {args.scenario!r} has no held-out eval_seeds to select on")
    n_sel = len(sc.eval_seeds) if args.select_episodes is None else int(args.select_episodes)
    if not 0 < n_sel <= len(sc.eval_seeds):
        raise ValueError(f"--select-episodes must be in 1..{len(sc.eval_seeds)}")
    duration = args.select_duration if args.select_duration is not None else sc.duration
    return grid, points, [int(s) for s in sc.eval_seeds[:n_sel]], duration


def _new_summary(out: Path, args: argparse.Namespace, grid: dict[str, list[Any]], train_args: list[str],
                 argv: list[str], select_seeds: list[int], duration: float) -> dict[str, Any]:
    """Create the sweep directory and its ``sweep.json`` (status ``running``).

    Written in place, not through results_directory: Ray Tune's storage and the trial commands recorded in
    sweep.json point into the directory; a killed sweep keeps its trials and resumes with ``--resume``."""
    from evaluate.engine.provenance import git_revision

    if (out / "sweep.json").is_file() and not args.overwrite:
        status = json.loads((out / "sweep.json").read_text()).get("status")
        if status in ("running", "incomplete"):
            raise OutputExistsError(f"{out} is an unfinished sweep (status {status}): resume it with: "
                                    f"{_resume_command(argv)}; or replace it with --overwrite")
    prepare_out_dir(out, args.overwrite, marker="sweep.json")
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    n_sel = len(select_seeds)
    summary: dict[str, Any] = {
        "command": "python -m train.sweep " + " ".join(shlex.quote(a) for a in argv), "algo": args.algo,
        "seeds": args.seeds, "grid": grid, "steps": args.steps,
        "scenario": args.scenario, "train_args": train_args, "which": args.which,
        "selection": {"metric": f"{METRIC}: mean position RMSE over the whole run, lower is better",
                      "seeds": f"{args.scenario} eval_seeds[0:{n_sel}] ({select_seeds[0]}..{select_seeds[-1]})",
                      "duration": duration},
        "versions": _versions(), "git": git_revision(), "status": "running",
        "started_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    write_json(out / "sweep.json", summary)
    return summary


def _resume_command(argv: list[str]) -> str:
    own = [a for a in argv if a not in ("--overwrite", "--resume")]
    if "--" in own:
        i = own.index("--")
        own = [*own[:i], "--resume", *own[i:]]
    else:
        own.append("--resume")
    return "python -m train.sweep " + " ".join(shlex.quote(a) for a in own)


def _resumed_summary(out: Path, args: argparse.Namespace, grid: dict[str, list[Any]], train_args: list[str]
                     ) -> dict[str, Any]:
    """The saved summary of the sweep in ``out``, checked against this command line (same grid, seeds...)."""
    path = out / "sweep.json"
    if not path.is_file():
        raise ValueError(f"--resume: {path} not found")
    summary = json.loads(path.read_text())
    given = {"algo": args.algo, "seeds": args.seeds, "grid": grid, "steps": args.steps, "train_args": train_args}
    differ = {k: (summary.get(k), v) for k, v in given.items() if json.dumps(summary.get(k)) != json.dumps(v)}
    if differ:
        raise ValueError(f"--resume: the sweep in {out} was started with other options (saved, given): {differ}")
    summary.setdefault("resumed_at", []).append(time.strftime("%Y-%m-%dT%H:%M:%S%z"))
    return summary


def _run_tune(args: argparse.Namespace, out: Path, ctx: dict[str, Any], points: list[dict[str, Any]],
              select_seeds: list[int]) -> tuple[Any, dict[str, Any], dict[str, Any]]:
    """The trials on Ray Tune (a new experiment, or ``Tuner.restore`` of a killed one: its unfinished and
    errored trials run again and resume their training runs), then M4 alone on the selection episodes."""
    import numpy as np
    from ray import tune

    from evaluate.engine.ray_backend import connect
    from evaluate.engine.runner import RunSpec, run

    started = connect(args.ray_address)
    try:
        import ray

        # by reference to the importable module (also when this file runs as __main__)
        from train.sweep import _tune_trainable as trial_fn

        trainable = tune.with_resources(tune.with_parameters(trial_fn, ctx=ctx), {"cpu": args.cpus_per_trial})
        experiment = out / "tune"
        if args.resume and tune.Tuner.can_restore(str(experiment)):
            tuner = tune.Tuner.restore(str(experiment), trainable, resume_unfinished=True, resume_errored=True)
        else:
            space = {"seed": tune.grid_search([int(s) for s in args.seeds]), "params": tune.grid_search(points)}
            tuner = tune.Tuner(
                trainable, param_space=space,
                tune_config=tune.TuneConfig(metric=METRIC, mode="min", max_concurrent_trials=args.max_concurrent,
                                            trial_dirname_creator=lambda t: f"trial_{t.trial_id}"),
                run_config=tune.RunConfig(name="tune", storage_path=str(out), verbose=args.verbose,
                                          failure_config=tune.FailureConfig(max_failures=args.max_failures)))
        results = tuner.fit()
        cluster = {"cpus": ray.cluster_resources().get("CPU")}
        over = {} if args.select_duration is None else {"duration": float(args.select_duration)}
        m4 = run(RunSpec(args.scenario, "M4", seeds=select_seeds, overrides=over, experiment="select",
                         decimate=10**6))
        return results, cluster, _summary(m4, np)
    finally:
        if started:
            import ray

            ray.shutdown()


def _collect_trials(results: Any, out: Path) -> tuple[list[dict[str, Any]], list[dict[str, Any]],
                                                      list[dict[str, Any]]]:
    """``(finished, failed, unfinished)`` trials. A trial counts as finished only with its metric reported and
    its training run complete (``COMPLETE.json``); a killed one is unfinished, with the command that resumes it."""
    rows, failed, unfinished = [], [], []
    for res in results:
        cfg = res.config or {}
        met = res.metrics or {}
        name = trial_name(int(cfg.get("seed", -1)), dict(cfg.get("params", {})))
        state = training_run_state(out / "trials" / name)
        if res.error is not None:
            failed.append({"name": name, "error": str(res.error)[:2000]})
        elif METRIC not in met or state is None or not state.complete:
            unfinished.append({"name": name, "training": "not started" if state is None else
                               "complete" if state.complete else state.message()})
        else:
            rows.append({"name": name, "seed": int(cfg["seed"]),
                         **{f"param_{k}": v for k, v in cfg["params"].items()},
                         "params": cfg["params"], METRIC: float(met[METRIC]),
                         "select_pos_rmse_ss": float(met["select_pos_rmse_ss"]),
                         "select_diverged": int(met["select_diverged"]), "num_timesteps": int(met["num_timesteps"]),
                         "train_wall_time_s": float(met["train_wall_time_s"]), "which": met["which"],
                         "dir": met["trial_dir"]})
    rows.sort(key=lambda r: (json.dumps(r["params"], sort_keys=True), r["seed"]))
    return rows, failed, unfinished


def _status(rows: list[Any], failed: list[Any], unfinished: list[Any]) -> str:
    """``done`` (every trial finished or failed, one at least finished), ``incomplete`` (trials left to resume)
    or ``failed``."""
    if unfinished:
        return "incomplete"
    return "done" if rows else "failed"


def _write_best(out: Path, rows: list[dict[str, Any]], summary: dict[str, Any], m4_sel: dict[str, Any]) -> None:
    """The best trial and grid point: ``best.json``, the ``best`` link, ``trials.csv``, ``learning_curves.png``."""
    import numpy as np

    best = min(rows, key=lambda r: r[METRIC])
    by_point: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        by_point.setdefault(json.dumps(r["params"], sort_keys=True), []).append(r)
    points_summary = [{"params": json.loads(k), "seeds": [r["seed"] for r in rs],
                       "mean_" + METRIC: float(np.mean([r[METRIC] for r in rs])),
                       "std_" + METRIC: float(np.std([r[METRIC] for r in rs], ddof=1)) if len(rs) > 1 else 0.0}
                      for k, rs in by_point.items()]
    best_point = min(points_summary, key=lambda p: p["mean_" + METRIC])
    summary.update({"best_trial": best, "grid_points": points_summary, "best_grid_point": best_point})
    write_json(out / "best.json", {"best_trial": best, "best_grid_point": best_point,
                                   "m4_pos_rmse": m4_sel["pos_rmse"]})
    link = out / "best"
    if link.is_symlink() or link.exists():
        link.unlink()
    os.symlink(Path(best["dir"]).relative_to(out), link)
    write_csv_rows(out / "trials.csv", [c for c in rows[0] if c != "params"], rows)
    plot_curves(rows, out / "learning_curves.png")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--" in argv:
        i = argv.index("--")
        own, train_args = argv[:i], argv[i + 1:]
        args = build_parser().parse_args(own)
    else:
        args, train_args = build_parser().parse_known_args(argv)
    try:
        summary = sweep(args, list(train_args), argv)
    except (ValueError, FileExistsError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if summary["status"] == "failed":
        print(f"error: every trial failed: {summary['failed_trials']}", file=sys.stderr)
        return 1
    if summary["status"] == "incomplete":
        print(f"error: {len(summary['unfinished_trials'])} trial(s) did not finish: resume the sweep with: "
              f"{_resume_command(argv)}", file=sys.stderr)
        return 1
    b, p = summary["best_trial"], summary["best_grid_point"]
    n_ok, n_failed = len(summary["trials"]), len(summary["failed_trials"])
    print(f"{n_ok} trials ({n_failed} failed) in {summary['wall_time_s']:.0f} s; "
          f"best trial {b['name']}: {METRIC} {b[METRIC]:.4f} m (M4 {summary['m4_pos_rmse']:.4f} m); best grid point "
          f"{p['params']} (mean {p['mean_' + METRIC]:.4f} m over seeds {p['seeds']}); {args.out / 'best'}")
    return 0


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
