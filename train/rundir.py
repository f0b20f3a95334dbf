"""The run directory of ``python -m train``: atomic files, checkpoints that survive a hard kill, the cleanup
before ``--resume``, and ``--overwrite``'s build-beside-then-swap.

What survives a ``SIGKILL`` (or an OOM kill, or a power loss):

* **Every file is whole or absent.** :func:`atomic_write` writes a temporary ``.<stem>.tmp-<pid><suffix>``
  beside the target, flushes it to disk (``fsync``), renames it over the target (``os.replace``) and flushes
  the directory. A kill leaves at most a temporary file, removed by the next ``--resume``.
* **A checkpoint counts once its manifest exists.** :func:`save_checkpoint` writes the model (policy and
  optimiser), then the replay buffer of an off-policy learner (SAC, TD3, TQC), then
  ``checkpoints/checkpoint_<N>_steps.json`` (:func:`agents.training_run.checkpoint_manifest_name`) holding the
  training-seed schedule, the cumulative wall time and the best validation return so far. Only the newest
  checkpoint keeps its replay buffer (one buffer of SAC's default 1 M transitions is ~0.3 GB); an older
  checkpoint resumes with an empty buffer, and says so.
* **Resuming cuts the run back to its checkpoint** (:func:`rewind_to_checkpoint`): files of later steps
  (checkpoints without a manifest, best models, learning-curve rows, SB3 ``progress.csv`` rows) are removed, so
  the resumed run has each evaluation row exactly once. TensorBoard event files cannot be cut: a killed
  segment's events beyond the checkpoint stay in its ``logs/run_<k>/``.
* **``--overwrite`` never removes the old run early** (:class:`RunTarget`): the new run is built in
  ``<out>.next`` beside it and swapped in when it is complete.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import re
import secrets
import shlex
import shutil
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.training_run import (
    CHECKPOINTS,
    COMPLETE_MARKER,
    LOCK_FILE,
    RUN_FORMAT,
    checkpoint_manifest_name,
    checkpoint_manifests,
    resume_command,
    stranded_run_message,
    training_run_state,
)
from evaluate.cli_common import OutputExistsError, partial_siblings, prepare_out_dir
from train.faults import pause_point

#: The directory a run replacing ``<out>`` (``--overwrite``) is built in, beside it.
REPLACEMENT_SUFFIX = ".next"
EVAL_CSV = "eval_metrics.csv"
BEST_DIR = "best"
BEST_MODEL = "best_model.zip"
_TMP_RE = re.compile(r"^\..*\.tmp-\d+")
_STEPS_RE = re.compile(r"_(\d+)_steps\.[a-z]+$")


# --------------------------------------------------------------------------------------------------
# atomic files
# --------------------------------------------------------------------------------------------------
def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: str | Path, write: Callable[[Path], Any]) -> Path:
    """``write(tmp)`` into a temporary file beside ``path``, then flush it and rename it over ``path``.

    ``write`` receives the temporary path (same suffix as ``path``, so SB3's ``save`` keeps it). A reader
    sees the old file or the new one, never a part; after a power loss the new one is on disk."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")
    try:
        write(tmp)
        pause_point("write")
        _fsync(tmp)
        os.replace(tmp, path)
        _fsync(path.parent)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def write_text(path: str | Path, text: str) -> Path:
    """:func:`atomic_write` of a text file."""
    return atomic_write(path, lambda tmp: tmp.write_text(text))


def write_json(path: str | Path, data: Any) -> Path:
    """:func:`atomic_write` of a JSON file (indented, one trailing newline)."""
    return write_text(path, json.dumps(data, indent=2, default=str) + "\n")


def link_atomically(src: Path, dst: Path) -> Path:
    """Make ``dst`` the same file as ``src`` (a hard link, a copy where links are not possible), atomically."""
    def link(tmp: Path) -> None:
        try:
            os.link(src, tmp)
        except OSError:
            shutil.copyfile(src, tmp)

    return atomic_write(dst, link)


def write_csv_rows(path: Path, fields: tuple[str, ...] | list[str], rows: list[dict[str, Any]]) -> Path:
    """:func:`atomic_write` of a CSV file with a header."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(fields), extrasaction="ignore")
    w.writeheader()
    w.writerows(rows)
    return write_text(path, buf.getvalue())


# --------------------------------------------------------------------------------------------------
# checkpoints
# --------------------------------------------------------------------------------------------------
def has_replay_buffer(model: Any) -> bool:
    """Whether ``model`` learns from a replay buffer (SAC, TD3, sb3-contrib's TQC...)."""
    return getattr(model, "replay_buffer", None) is not None


@dataclass(frozen=True)
class Checkpoint:
    """A resumable state of a run.

    Attributes:
        steps: ``num_timesteps`` of the model.
        model: The SB3 archive (policy, optimiser, step count).
        replay_buffer: The replay buffer saved with it, or ``None`` (on-policy, or removed: see ``gap``).
        schedule: The training-seed schedule (:meth:`train.residual_env.ResidualVecEnv.schedule_state`), or ``None``.
        wall_time_s: Training wall time of the run up to this checkpoint.
        gap: What this checkpoint cannot restore (empty when it restores everything).
    """

    steps: int
    model: Path
    replay_buffer: Path | None
    schedule: dict[str, Any] | None
    wall_time_s: float
    gap: str = ""


def save_checkpoint(model: Any, run_dir: Path, *, schedule: dict[str, Any] | None, wall_time_s: float) -> Checkpoint:
    """Checkpoint ``model`` at its ``num_timesteps``: model, replay buffer, then the manifest (module docstring)."""
    steps = int(model.num_timesteps)
    d = Path(run_dir) / CHECKPOINTS
    model_path = atomic_write(d / f"model_{steps}_steps.zip", model.save)
    pause_point("checkpoint")
    buffer = None
    if has_replay_buffer(model):
        buffer = atomic_write(d / f"model_replay_buffer_{steps}_steps.pkl", model.save_replay_buffer)
    write_json(d / checkpoint_manifest_name(steps), {
        "num_timesteps": steps, "model": model_path.name, "replay_buffer": None if buffer is None else buffer.name,
        "schedule": schedule, "wall_time_s": round(float(wall_time_s), 2),
        "saved_at": time.strftime("%Y-%m-%dT%H:%M:%S%z")})
    for old in d.glob("model_replay_buffer_*_steps.pkl"):  # the newest buffer only (see the module docstring)
        if old != buffer:
            old.unlink()
    return Checkpoint(steps, model_path, buffer, schedule, float(wall_time_s))


def latest_checkpoint(run_dir: Path, config: dict[str, Any]) -> Checkpoint | None:
    """The newest complete checkpoint of the run (``None`` when there is none to resume from)."""
    for steps, manifest in reversed(checkpoint_manifests(run_dir)):
        data = json.loads(manifest.read_text())
        model = manifest.parent / data["model"]
        if not model.is_file():
            continue
        buffer = manifest.parent / data["replay_buffer"] if data.get("replay_buffer") else None
        gap = ""
        if buffer is not None and not buffer.is_file():
            gap = (f"the replay buffer of checkpoint {steps} was removed (only the newest checkpoint keeps one): "
                   "the learner resumes with an empty buffer")
            buffer = None
        return Checkpoint(steps, model, buffer, data.get("schedule"), float(data.get("wall_time_s", 0.0)), gap)
    if int(config.get("run_format", 1)) < RUN_FORMAT:
        return _legacy_checkpoint(run_dir, config)
    return None


def _legacy_checkpoint(run_dir: Path, config: dict[str, Any]) -> Checkpoint | None:
    """The newest readable model of a run written before checkpoint manifests (SB3's ``CheckpointCallback`` files,
    which a kill could leave half-written: each is checked)."""
    import zipfile

    cands: list[tuple[int, Path, Path | None]] = []
    if (run_dir / "model.zip").is_file():
        rb = run_dir / "replay_buffer.pkl"
        cands.append((int(config.get("num_timesteps", 0)), run_dir / "model.zip", rb if rb.is_file() else None))
    for f in (run_dir / CHECKPOINTS).glob("model_*_steps.zip"):
        m = re.fullmatch(r"model_(\d+)_steps\.zip", f.name)
        if m:
            rb = f.parent / f"model_replay_buffer_{m.group(1)}_steps.pkl"
            cands.append((int(m.group(1)), f, rb if rb.is_file() else None))
    for steps, model, rb in sorted(cands, key=lambda c: (c[0], c[1].name == "model.zip"), reverse=True):
        try:
            with zipfile.ZipFile(model) as z:
                if z.testzip() is not None:
                    continue
        except (OSError, zipfile.BadZipFile):
            continue
        return Checkpoint(steps, model, rb, None, float(config.get("wall_time_s", 0.0)),
                          "a run of the format before checkpoint manifests: the training-seed schedule restarts")
    return None


def _steps_of(path: Path) -> int | None:
    m = _STEPS_RE.search(path.name)
    return int(m.group(1)) if m else None


def rewind_to_checkpoint(run_dir: Path, steps: int) -> list[str]:
    """Remove what the run wrote after checkpoint ``steps`` (module docstring); returns what was removed or cut."""
    removed: list[str] = []
    for p in list(run_dir.rglob(".*")):
        if p.is_file() and _TMP_RE.match(p.name):
            p.unlink()
            removed.append(str(p.relative_to(run_dir)))
    for sub in (CHECKPOINTS, BEST_DIR):
        for p in sorted((run_dir / sub).glob("*_steps.*")):
            n = _steps_of(p)
            if n is not None and n > steps:
                p.unlink()
                removed.append(str(p.relative_to(run_dir)))
    _relink_best(run_dir / BEST_DIR)
    if (run_dir / COMPLETE_MARKER).exists():  # a finished run continued to more steps is unfinished again
        (run_dir / COMPLETE_MARKER).unlink()
        removed.append(COMPLETE_MARKER)
    removed += truncate_csv(run_dir / EVAL_CSV, "timesteps", steps)
    for progress in sorted((run_dir / "logs").glob("run_*/progress.csv")):
        removed += truncate_csv(progress, "time/total_timesteps", steps)
    return removed


def save_best(model: Any, run_dir: Path) -> Path:
    """Save the best model so far as ``best/best_model_<N>_steps.zip`` and make ``best/best_model.zip`` it."""
    d = Path(run_dir) / BEST_DIR
    versioned = atomic_write(d / f"best_model_{int(model.num_timesteps)}_steps.zip", model.save)
    return link_atomically(versioned, d / BEST_MODEL)


def _relink_best(best_dir: Path) -> None:
    """``best/best_model.zip`` is the newest remaining best version; with none left (all cut), it goes too."""
    versions = sorted(best_dir.glob("best_model_*_steps.zip"), key=lambda p: _steps_of(p) or 0)
    if versions:
        link_atomically(versions[-1], best_dir / BEST_MODEL)
    elif (best_dir / BEST_MODEL).is_file() and _run_format(best_dir.parent) >= RUN_FORMAT:
        (best_dir / BEST_MODEL).unlink()


def _run_format(run_dir: Path) -> int:
    try:
        return int(json.loads((run_dir / "config.json").read_text()).get("run_format", 1))
    except (OSError, ValueError):
        return 1


def read_eval_csv(path: str | os.PathLike) -> list[dict[str, str]]:
    """The rows of a run's ``eval_metrics.csv`` (none when it does not exist)."""
    p = Path(path)
    if not p.exists():
        return []
    with p.open() as f:
        return list(csv.DictReader(f))


def truncate_csv(path: Path, column: str, steps: int) -> list[str]:
    """Keep the rows of ``path`` whose ``column`` is at most ``steps`` (and that a kill left whole)."""
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        fields = reader.fieldnames or []
        rows = list(reader)
    kept = []
    for r in rows:
        try:
            if float(r[column]) <= steps and None not in r.values():
                kept.append(r)
        except (KeyError, TypeError, ValueError):
            continue
    if len(kept) == len(rows):
        return []
    write_csv_rows(path, fields, kept)
    return [f"{len(rows) - len(kept)} row(s) of {path.name} after step {steps}"]


def mark_complete(run_dir: Path, config: dict[str, Any]) -> Path:
    """Write :data:`agents.training_run.COMPLETE_MARKER` (last: the run finished)."""
    return write_json(Path(run_dir) / COMPLETE_MARKER, {
        "num_timesteps": int(config["num_timesteps"]), "steps": int(config["steps"]),
        "wall_time_s": config["wall_time_s"], "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "versions": config.get("versions", {})})


# --------------------------------------------------------------------------------------------------
# where a run is written: in place, or beside the run it replaces
# --------------------------------------------------------------------------------------------------
def replacement_dir(out: Path) -> Path:
    """Where a run replacing ``out`` is built (``--overwrite``): ``<out>.next``, beside it."""
    return out.with_name(out.name + REPLACEMENT_SUFFIX)


@dataclass(frozen=True)
class RunTarget:
    """Where a run is written (``work``) and where it lives once complete (``out``).

    ``work`` is ``out`` itself, or ``<out>.next`` for a run replacing ``out``; :meth:`commit` swaps it in.
    """

    out: Path
    work: Path
    resume: bool

    @property
    def replaces(self) -> bool:
        return self.work != self.out

    def commit(self) -> None:
        """Move a complete replacement into place (the old run is removed only now)."""
        if not self.replaces:
            return
        if self.out.exists():
            old = self.out.with_name(f".{self.out.name}.replaced-{os.getpid()}-{secrets.token_hex(3)}")
            self.out.rename(old)
            self.work.rename(self.out)
            shutil.rmtree(old)
        else:
            self.work.rename(self.out)


@contextlib.contextmanager
def run_lock(run_dir: Path) -> Iterator[None]:
    """Hold the run's lock while writing it: a second process into the same run is refused (not interleaved)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:  # not POSIX
        yield
        return
    with (run_dir / LOCK_FILE).open("a") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise FileExistsError(f"{run_dir} is being written by another live process") from None
        yield


def plan_run(out: str | Path, *, resume: bool, overwrite: bool) -> RunTarget:
    """Decide where a run is written; refuses (``ValueError``/``FileExistsError``) what would lose work.

    * ``--resume``: the unfinished replacement ``<out>.next`` if there is one, else ``out``; a missing ``out``
      names the partial directories of killed runs that hold its work.
    * a new run: ``out`` when it does not exist (or is empty); an existing run only with ``--overwrite`` (then
      built in ``<out>.next``); an unfinished run or a killed run's partial directory is named with the command
      that resumes it.
    """
    out = Path(out)
    repl = replacement_dir(out)
    if not out.exists() and _is_complete_run(repl):  # killed between the two renames of a swap
        repl.rename(out)
    if resume:
        if (repl / "config.json").is_file():
            return RunTarget(out, repl, True)
        if not (out / "config.json").is_file():
            raise ValueError(f"--resume: {out / 'config.json'} not found" + _partials_hint(out))
        return RunTarget(out, out, True)
    partials = killed_training_partials(out)
    if partials and not overwrite:
        raise FileExistsError(_partials_hint(out).lstrip("; ") + "; or pass --overwrite to start a new run")
    if not out.exists() or (out.is_dir() and not any(out.iterdir())):
        return RunTarget(out, out, False)
    state = training_run_state(out)
    if state is not None and not state.complete and not overwrite:
        raise OutputExistsError(f"{state.message()}; or replace it with --overwrite")
    prepare_out_dir(out, overwrite)
    if repl.exists():
        raise OutputExistsError(f"an unfinished run replacing {out} is in {repl}: resume it with "
                                f"{resume_command(out)}, or remove it with: rm -r {shlex.quote(str(repl))}")
    return RunTarget(out, repl, False)


def _is_complete_run(path: Path) -> bool:
    state = training_run_state(path)
    return state is not None and state.complete


def killed_training_partials(out: Path) -> list[Path]:
    """Hidden partial directories ``.<out>.partial-<pid>-<hex>`` of training runs whose process is gone (what a
    killed run of the layout that trained in a hidden sibling left)."""
    return [p for p, alive in partial_siblings(out) if not alive and (p / "config.json").is_file()]


def _partials_hint(out: Path) -> str:
    parts = []
    for p in killed_training_partials(out):
        ckpt = latest_checkpoint(p, json.loads((p / "config.json").read_text()))
        got = f"{ckpt.steps} steps in {ckpt.model.relative_to(p)}" if ckpt else "no readable checkpoint"
        parts.append(stranded_run_message(p, out, got))
    return "".join("; " + s for s in parts)


# --------------------------------------------------------------------------------------------------
# checking a run directory
# --------------------------------------------------------------------------------------------------
def check_run_directory(run_dir: str | Path) -> list[str]:
    """What is wrong with a finished run directory (empty: nothing): no :data:`COMPLETE_MARKER`, fewer steps
    than requested (SB3 ends at a whole rollout: PPO may do more), a model or checkpoint that does not load or
    holds other steps than its name says, learning-curve rows other than one per scheduled evaluation, a
    temporary file left behind."""
    from train.algos import ALGORITHMS

    run = Path(run_dir)
    problems: list[str] = []
    cfg = json.loads((run / "config.json").read_text())
    steps = int(cfg["num_timesteps"])
    marker = run / COMPLETE_MARKER
    if not marker.is_file():
        return [f"{run}: no {COMPLETE_MARKER}"]
    done = json.loads(marker.read_text())
    if int(done["num_timesteps"]) != steps or steps < int(cfg["steps"]):
        problems.append(f"{COMPLETE_MARKER} says {done['num_timesteps']} steps, config.json {steps}, "
                        f"requested {cfg['steps']}")
    cls = ALGORITHMS[cfg["algo"]]
    zips = [run / "model.zip", *(run / CHECKPOINTS).glob("model_*_steps.zip"), *(run / BEST_DIR).glob("*.zip")]
    for z in zips:
        try:
            n = int(cls.load(z, device="cpu").num_timesteps)
        except Exception as exc:  # noqa: BLE001 - every failure to load is a finding
            problems.append(f"{z.relative_to(run)} does not load: {type(exc).__name__}: {exc}")
            continue
        expected = steps if z.name == "model.zip" else _steps_of(z)
        if expected is not None and n != expected:
            problems.append(f"{z.relative_to(run)} holds {n} steps")
    eval_freq = int(cfg["eval"]["eval_freq"])
    if eval_freq > 0:
        every = max(eval_freq // int(cfg["n_envs"]), 1) * int(cfg["n_envs"])
        rows = [int(float(r["timesteps"])) for r in read_eval_csv(run / EVAL_CSV)]
        if rows != list(range(0, steps + 1, every)):
            problems.append(f"{EVAL_CSV} rows at steps {rows}, expected 0, {every}, ... {steps}")
    problems += [f"temporary file left: {p.relative_to(run)}" for p in run.rglob(".*") if _TMP_RE.match(p.name)]
    return problems
