"""Copy a run's exported actor into ``agents/pretrained/`` with its provenance and measured figures.

    python -m train.ship RUN_DIR [--which best|final] [--name m4_residual] [--label M4+residual] [--dest DIR]
    python -m train.ship RUN_SEED0 RUN_SEED1 RUN_SEED2 --name sac --label SAC   # one family over training seeds

Writes ``agents/pretrained/<name>.npz`` (the actor's weights) and ``<name>.json`` (format, residual config,
training command, seed, steps, wall time, versions and, with ``--compare``, the figures of
``python -m evaluate compare --json``, without the per-episode lists). An unfinished run (no ``COMPLETE.json``)
is refused, with the command that resumes it.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from agents.training_run import training_run_state


def ship(run_dir: str | Path, which: str = "best", name: str = "m4_residual", compare: str | None = None,
         dest: str | Path | None = None, label: str | None = None) -> Path:
    from agents.residual import PRETRAINED_DIR

    run = Path(run_dir)
    state = training_run_state(run)
    if state is not None and not state.complete:
        raise SystemExit(f"train.ship: {state.message()}")
    src = run / f"policy_{which}.json"
    if not src.exists():
        raise SystemExit(f"{src} not found")
    meta = json.loads(src.read_text())
    out_dir = Path(dest) if dest is not None else PRETRAINED_DIR
    out_dir.mkdir(parents=True, exist_ok=True)
    npz = out_dir / f"{name}.npz"
    shutil.copyfile(run / meta["weights"], npz)
    meta["weights"] = npz.name
    if label:
        meta["name"] = label
    run_cfg = json.loads((run / "config.json").read_text())
    meta["run"] = {"out": str(run), "num_timesteps": run_cfg["num_timesteps"], "wall_time_s": run_cfg["wall_time_s"],
                   "segments": run_cfg["segments"], "eval": run_cfg["eval"], "residual": run_cfg["residual"],
                   **({"init_from": run_cfg["init_from"]} if run_cfg.get("init_from") else {}),
                   "validation_curve": validation_curve(run)}
    if compare:
        rep = json.loads(Path(compare).read_text())
        rep.pop("per_episode", None)
        meta["measured"] = rep
    js = out_dir / f"{name}.json"
    js.write_text(json.dumps(meta, indent=2) + "\n")
    return js


def validation_curve(run: str | Path) -> dict[str, list[float]]:
    """The run's validation record (``eval_metrics.csv``) as columns of floats, sorted by RL steps: what the
    learning-curve figure of ``python -m evaluate learned`` draws from the shipped ``.json``.

    A run started ``--init-from`` another run's model continues that run's curve: the earlier run's rows up to the
    model's steps, then this run's from the model's steps on (its step-0 row is that model again), through any
    chain of such runs. Its ``mean_reward`` column is each run's own objective.
    """
    return _curve_and_offset(Path(run))[0]


def _curve_and_offset(run: Path) -> tuple[dict[str, list[float]], float]:
    """:func:`validation_curve` and the RL steps it adds to this run's own step counter (the steps of the chain of
    ``--init-from`` runs before it)."""
    from train.callbacks import read_eval_csv

    rows = sorted(read_eval_csv(run / "eval_metrics.csv"), key=lambda r: float(r["timesteps"]))
    if not rows:
        return {}, 0.0
    curve = {key: [float(r[key]) if r.get(key) not in (None, "") else float("nan") for r in rows] for key in rows[0]}
    config = run / "config.json"
    start = json.loads(config.read_text()).get("init_from") if config.is_file() else None
    if not start or not start.get("run") or not (Path(start["run"]) / "eval_metrics.csv").is_file():
        return curve, 0.0
    before, before_offset = _curve_and_offset(Path(start["run"]))
    offset = before_offset + float(start["num_timesteps"])
    keep = [i for i, t in enumerate(before.get("timesteps", [])) if t <= offset]
    later = [i for i, t in enumerate(curve["timesteps"]) if t > 0]
    shift = {"timesteps": offset, "wall_time_s": before["wall_time_s"][keep[-1]] if keep else 0.0}
    return {key: [before[key][i] if key in before else float("nan") for i in keep]
            + [curve[key][i] + shift.get(key, 0.0) for i in later] for key in curve}, offset


def ship_family(runs: list[str | Path], name: str, label: str, dest: str | Path | None = None) -> Path:
    """Ship a family of training runs (one per training seed): every seed's best validation checkpoint to
    ``<dest>/seeds/<name>_seed<S>``, and the one with the highest mean validation return over the checkpoints
    of all seeds (``EvalCallback`` on validation seeds; the test seeds play no part) as ``<dest>/<name>``, its
    ``.json`` recording the rule and every candidate."""
    from agents.residual import PRETRAINED_DIR
    from train.callbacks import read_eval_csv

    out_dir = Path(dest) if dest is not None else PRETRAINED_DIR
    candidates = []
    for run in map(Path, runs):
        rows = read_eval_csv(run / "eval_metrics.csv")
        if not rows:
            raise SystemExit(f"{run}: no validation evaluations in eval_metrics.csv")
        row = max(rows, key=lambda r: float(r["mean_reward"]))
        which = "best" if (run / "policy_best.json").exists() else "final"
        seed = json.loads((run / "config.json").read_text())["seed"]
        ship(run, which, f"{name}_seed{seed}", dest=out_dir / "seeds", label=f"{label}:seed={seed}")
        candidates.append({"run": str(run), "which": which, "best_validation_return": float(row["mean_reward"]),
                           "best_at_steps": int(float(row["timesteps"]))})
    chosen = max(candidates, key=lambda c: c["best_validation_return"])
    js = ship(chosen["run"], chosen["which"], name, dest=out_dir, label=label)
    meta = json.loads(js.read_text())
    meta["selection"] = {"rule": "highest mean validation return over the checkpoints of all training seeds "
                                 "(EvalCallback on the first validation seeds)",
                         "candidates": candidates, "chosen": chosen["run"], "steps": chosen["best_at_steps"]}
    js.write_text(json.dumps(meta, indent=2) + "\n")
    return js


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m train.ship", description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir", nargs="+", help="one run, or one run per training seed (then: the family's best)")
    p.add_argument("--which", choices=("best", "final"), default="best")
    p.add_argument("--name", default="m4_residual")
    p.add_argument("--compare", default=None, help="JSON written by python -m evaluate compare --json")
    p.add_argument("--dest", default=None, help="destination directory (default agents/pretrained)")
    p.add_argument("--label", default=None, help="the policy's name in tables (e.g. PPO)")
    args = p.parse_args(argv)
    if len(args.run_dir) > 1:
        print(ship_family(args.run_dir, args.name, args.label or args.name, args.dest))
    else:
        print(ship(args.run_dir[0], args.which, args.name, args.compare, args.dest, args.label))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
