"""A test hook that stops a training process at a named point, so that a test can ``SIGKILL`` it there.

With ``ROVTRACK_PAUSE_AT=<point>:<k>`` in its environment, the process pauses at the ``k``-th time (1-based) it
passes ``<point>``: it writes its pid into the file ``$ROVTRACK_PAUSE_FILE`` and sleeps until it is killed.
The points (:data:`POINTS`):

* ``step``: a training step (after the environments stepped, before the learner sees the transition);
* ``write``: inside an atomic file write, the temporary file written, not yet renamed into place;
* ``checkpoint``: inside a checkpoint, its model file in place, its replay buffer and manifest not yet written;
* ``eval``: inside a validation, its episodes run, its learning-curve row not yet written.

Without the variable (every normal run), :func:`pause_point` returns at once.
"""

from __future__ import annotations

import os
import subprocess
import time
from collections import Counter
from pathlib import Path

POINTS = ("step", "write", "checkpoint", "eval")
PAUSE_AT_ENV = "ROVTRACK_PAUSE_AT"
PAUSE_FILE_ENV = "ROVTRACK_PAUSE_FILE"


def _parse(spec: str | None) -> tuple[str, int] | None:
    if not spec:
        return None
    point, _, count = spec.partition(":")
    if point not in POINTS or not count.isdigit() or int(count) < 1:
        raise ValueError(f"{PAUSE_AT_ENV} must be <point>:<k> with point in {POINTS} and k >= 1, got {spec!r}")
    return point, int(count)


_TARGET = _parse(os.environ.get(PAUSE_AT_ENV))
_PASSED: Counter[str] = Counter()


def pause_point(point: str) -> None:
    """Pause here forever if ``$ROVTRACK_PAUSE_AT`` names this passage of ``point`` (see the module docstring)."""
    if _TARGET is None or point != _TARGET[0]:
        return
    _PASSED[point] += 1
    if _PASSED[point] != _TARGET[1]:
        return
    flag = os.environ.get(PAUSE_FILE_ENV)
    if flag:
        tmp = Path(flag + ".tmp")
        tmp.write_text(str(os.getpid()))
        os.replace(tmp, flag)
    while True:  # until SIGKILL
        time.sleep(3600)


def start_pausing(argv: list[str], log: Path, pause: str | None = None) -> tuple[subprocess.Popen, Path]:
    """Start ``argv`` (from the project's root, in its own process group, output to ``log``) so that it pauses
    at ``pause`` (``"<point>:<k>"``; ``None``: it never pauses). Returns the process and the file it writes
    when paused (``log`` with the suffix ``.paused``). Kill it with ``os.killpg(proc.pid, signal.SIGKILL)``."""
    root = Path(__file__).resolve().parents[1]
    flag = log.with_suffix(".paused")
    env = {k: v for k, v in os.environ.items() if k not in (PAUSE_AT_ENV, PAUSE_FILE_ENV)}
    env.update({"PYTHONPATH": str(root), "PYTHONUNBUFFERED": "1"})
    if pause:
        _parse(pause)
        env.update({PAUSE_AT_ENV: pause, PAUSE_FILE_ENV: str(flag)})
    with log.open("w") as f:
        proc = subprocess.Popen(argv, cwd=root, env=env, stdout=f, stderr=subprocess.STDOUT, start_new_session=True)
    return proc, flag
