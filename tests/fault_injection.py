"""Fault injection for the executors' tests: a task hook (``execute_task(hook=...)``) that kills or fails a task once.

Ray pickles the hook to its workers by reference unless told otherwise: ``tests/test_ray.py`` registers this module
to be pickled by value (``cloudpickle.register_pickle_by_value``), so the workers need not import ``tests``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path


@dataclass
class CrashOnce:
    """Fault injection for tests: kill the process running task ``task_index`` the first time it reaches ``when``.

    The first time, a marker file ``<marker_dir>/crashed-<task_index>`` is written and the process exits with
    ``os._exit(1)`` (as a worker killed by the OS); later attempts find the marker and run normally. With
    ``mode="raise"`` it raises ``RuntimeError`` instead. Every call is appended to ``<marker_dir>/calls.log``.
    """

    marker_dir: str
    task_index: int = 0
    when: str = "progress"
    mode: str = "exit"

    def __call__(self, task_index: int, event: str) -> None:
        d = Path(self.marker_dir)
        with (d / "calls.log").open("a") as f:
            f.write(f"{task_index} {event} {os.getpid()}\n")
        if task_index != self.task_index or event != self.when:
            return
        marker = d / f"crashed-{task_index}"
        if marker.exists():
            return
        marker.write_text(f"{os.getpid()}\n")
        if self.mode == "raise":
            raise RuntimeError(f"injected failure in task {task_index}")
        os._exit(1)
