"""What a training run directory of ``python -m train`` holds, and whether the run finished.

``python -m train`` writes into its run directory as it goes (every file atomically, :mod:`train.rundir`) and
writes :data:`COMPLETE_MARKER` last, when the requested steps are done and the final model and exported actors
are saved. A run directory without it is *unfinished*: killed, interrupted, or still running. Its resumable
state is the newest checkpoint with a manifest (:func:`checkpoint_manifest_name`), written after the checkpoint's
model and replay buffer.

Everything that loads a run directory (:meth:`agents.residual.ResidualPolicy.load`, hence ``evaluate
--policies DIR``, and ``python -m train.ship``) asks :func:`training_run_state` and names an unfinished run
with the command that resumes it (:meth:`TrainingRunState.message`).

A run directory written before the marker existed (its ``config.json`` has no ``run_format``) counts as
finished when it holds ``model.zip`` and ``num_timesteps >= steps``.

This module needs the standard library only (no SB3, no torch).
"""

from __future__ import annotations

import json
import re
import shlex
from dataclasses import dataclass
from pathlib import Path

#: Written last into a run directory: the run finished (step count, time, versions).
COMPLETE_MARKER = "COMPLETE.json"
#: Held (``flock``) by the process that writes the run; the kernel releases it when that process dies.
LOCK_FILE = ".lock"
#: ``config.json``'s ``run_format`` of runs that write :data:`COMPLETE_MARKER` and checkpoint manifests.
RUN_FORMAT = 2
CHECKPOINTS = "checkpoints"
_MANIFEST_RE = re.compile(r"^checkpoint_(\d+)_steps\.json$")


def checkpoint_manifest_name(steps: int) -> str:
    """The file that makes checkpoint ``steps`` complete (written after its model and replay buffer)."""
    return f"checkpoint_{int(steps)}_steps.json"


def checkpoint_manifests(run_dir: str | Path) -> list[tuple[int, Path]]:
    """``[(steps, manifest path), ...]`` of the run's complete checkpoints, oldest first."""
    d = Path(run_dir) / CHECKPOINTS
    if not d.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in d.iterdir() if (m := _MANIFEST_RE.match(p.name))]
    return sorted(found)


def is_being_written(run_dir: str | Path) -> bool:
    """Whether a live process holds the run's :data:`LOCK_FILE` (a killed one holds nothing)."""
    path = Path(run_dir) / LOCK_FILE
    if not path.is_file():
        return False
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock is taken either
        return False
    with path.open("a") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            return True
        fcntl.flock(f, fcntl.LOCK_UN)
    return False


def resume_command(run_dir: str | Path) -> str:
    """The command line that continues the run in ``run_dir`` to its requested steps."""
    return f"python -m train --out {shlex.quote(str(run_dir))} --resume"


def stranded_run_message(partial: str | Path, out: str | Path, got: str = "") -> str:
    """Name the hidden partial directory ``partial`` that a killed training run into ``out`` left (the layout
    that trained in a hidden sibling), with the commands that resume it (moved into place) or remove it."""
    partial, out = Path(partial), Path(out)
    dest = out if not out.exists() else out.with_name(out.name + ".recovered")
    return (f"the work of a killed training run is in {partial}{f' ({got})' if got else ''}: resume it with: "
            f"mv {shlex.quote(str(partial))} {shlex.quote(str(dest))} && {resume_command(dest)}; or remove it "
            f"with: rm -r {shlex.quote(str(partial))}")


@dataclass(frozen=True)
class TrainingRunState:
    """Where a training run stands.

    Attributes:
        path: The run directory.
        complete: Whether the run finished (:data:`COMPLETE_MARKER`, or a finished run of the format before it).
        steps: The requested total steps (``config.json``).
        checkpoint_steps: Steps of the newest complete checkpoint (``None`` without one).
    """

    path: Path
    complete: bool
    steps: int | None
    checkpoint_steps: int | None

    def message(self) -> str:
        """One sentence naming an unfinished run, how far it got, and the command that resumes it."""
        got = (f"its newest complete checkpoint is at {self.checkpoint_steps} of {self.steps} steps"
               if self.checkpoint_steps is not None else
               f"it has no complete checkpoint yet (of {self.steps} steps: resuming starts it again)")
        if is_being_written(self.path):
            return (f"{self.path} is a training run still being written by a live process (no {COMPLETE_MARKER} "
                    f"yet); {got}")
        return (f"{self.path} is an unfinished training run (no {COMPLETE_MARKER}: killed or interrupted); {got}; "
                f"resume it with: {resume_command(self.path)}")


def training_run_state(path: str | Path) -> TrainingRunState | None:
    """The state of the training run directory ``path``; ``None`` when it is not one (no ``config.json`` with a
    ``residual`` section)."""
    run = Path(path)
    cfg_path = run / "config.json"
    if not cfg_path.is_file():
        return None
    try:
        cfg = json.loads(cfg_path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(cfg, dict) or "residual" not in cfg:
        return None
    steps = cfg.get("steps")
    manifests = checkpoint_manifests(run)
    ckpt = manifests[-1][0] if manifests else None
    if cfg.get("run_format", 1) >= RUN_FORMAT:
        complete = (run / COMPLETE_MARKER).is_file()
    else:  # written before the marker: finished when the final model holds the requested steps
        complete = (run / "model.zip").is_file() and int(cfg.get("num_timesteps", 0)) >= int(steps or 0)
    return TrainingRunState(run, complete, None if steps is None else int(steps), ckpt)


def unfinished_run_state(path: str | Path) -> TrainingRunState | None:
    """The state of the training run that holds ``path`` (the run directory, or a file in it or in its
    ``best/``/``checkpoints/``) when that run is unfinished; else ``None``."""
    p = Path(path)
    for cand in (p, p.parent, p.parent.parent):
        state = training_run_state(cand)
        if state is not None:
            return None if state.complete else state
    return None
