"""Evaluation of ROVTrack policies: identical episodes for every policy, SPEC.md §6 metrics, tables, figures.

* :mod:`evaluate.metrics.tracking` -- the metrics on recorded time series (pure NumPy).
* :mod:`evaluate.engine.policies` -- :func:`resolve_policy`: ``"M4:gamma=2"``, a saved SB3 model, ``"module:Class"``.
* :mod:`evaluate.engine.runner` -- :class:`RunSpec`, :func:`run` (one run, batched); :mod:`evaluate.engine.tasks` --
  :func:`run_many` (the local executor: task plan, worker processes, progress bar).
* :mod:`evaluate.studies.paper`, :mod:`evaluate.output.report` -- the paper reproduction and its ``report.md``.
* :mod:`evaluate.cli` -- ``python -m evaluate [run|paper|list]``.
"""

from __future__ import annotations

from evaluate.engine.policies import ResolvedPolicy, resolve_policy
from evaluate.engine.runner import RunResult, RunSpec, check_identical_episodes, run, run_group
from evaluate.engine.tasks import run_many

__all__ = ["ResolvedPolicy", "RunResult", "RunSpec", "check_identical_episodes", "resolve_policy", "run",
           "run_group", "run_many"]
