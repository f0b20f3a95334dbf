"""Evaluation of ROVTrack policies: identical episodes for every policy, SPEC.md §6 metrics, tables, figures.

* :mod:`evaluate.metrics` -- the metrics on recorded time series (pure NumPy).
* :mod:`evaluate.policies` -- :func:`resolve_policy`: ``"M4:gamma=2"``, a saved SB3 model, ``"module:Class"``.
* :mod:`evaluate.runner` -- :class:`RunSpec`, :func:`run` (one run, batched); :mod:`evaluate.tasks` --
  :func:`run_many` (the local executor: task plan, worker processes, progress bar).
* :mod:`evaluate.paper`, :mod:`evaluate.report` -- the paper reproduction and its ``report.md``.
* :mod:`evaluate.cli` -- ``python -m evaluate [run|paper|list]``.
"""

from __future__ import annotations

from evaluate._name_clash import check_name_clash

check_name_clash()  # before anything else: Hugging Face's distribution ``evaluate`` claims this name too

from evaluate.policies import ResolvedPolicy, resolve_policy  # noqa: E402
from evaluate.runner import RunResult, RunSpec, check_identical_episodes, run, run_group  # noqa: E402
from evaluate.tasks import run_many  # noqa: E402

__all__ = ["ResolvedPolicy", "RunResult", "RunSpec", "check_identical_episodes", "resolve_policy", "run",
           "run_group", "run_many"]
