"""Copy a run's exported actor into ``agents/pretrained/`` with its provenance and measured figures.

    python -m train.ship RUN_DIR [--which best|final] [--name m4_residual] [--label M4+residual] [--dest DIR]

Writes ``agents/pretrained/<name>.npz`` (the actor's weights) and ``<name>.json`` (format, residual config,
training command, seed, steps, wall time, versions and, with ``--compare``, the figures of
``python -m train.compare --json``, without the per-episode lists).
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path


def ship(run_dir: str | Path, which: str = "best", name: str = "m4_residual", compare: str | None = None,
         dest: str | Path | None = None, label: str | None = None) -> Path:
    from agents.residual import PRETRAINED_DIR

    run = Path(run_dir)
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
                   "segments": run_cfg["segments"], "eval": run_cfg["eval"], "residual": run_cfg["residual"]}
    if compare:
        rep = json.loads(Path(compare).read_text())
        rep.pop("per_episode", None)
        meta["measured"] = rep
    js = out_dir / f"{name}.json"
    js.write_text(json.dumps(meta, indent=2) + "\n")
    return js


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m train.ship", description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir")
    p.add_argument("--which", choices=("best", "final"), default="best")
    p.add_argument("--name", default="m4_residual")
    p.add_argument("--compare", default=None, help="JSON written by python -m train.compare --json")
    p.add_argument("--dest", default=None, help="destination directory (default agents/pretrained)")
    p.add_argument("--label", default=None, help="the policy's name in tables (e.g. PPO)")
    args = p.parse_args(argv)
    print(ship(args.run_dir, args.which, args.name, args.compare, args.dest, args.label))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
