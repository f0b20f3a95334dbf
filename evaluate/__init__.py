"""Evaluation of ROVTrack policies: identical episodes for every policy, metrics, tables, figures, studies.

By job, in layers that point one way (``tests/test_architecture.py``):

* :mod:`evaluate.metrics` -- the metrics on recorded time series (:mod:`~evaluate.metrics.tracking`) and across
  training seeds (:mod:`~evaluate.metrics.rl_stats`).
* :mod:`evaluate.engine` -- :func:`resolve_policy` (``"M4:gamma=2"``, a shipped learned policy, a saved SB3 model,
  ``"module:Class"``), :class:`RunSpec` and :func:`run` (one run, batched), :func:`run_many` (the local
  executor), the Ray backend, the provenance of a run.
* :mod:`evaluate.output` -- tables, figures, an ordinary run's report, the results directory.
* :mod:`evaluate.studies` -- the paper reproduction, the robustness study, the learned-baselines table, a learned
  policy against its base, the residual's ablation.
* :mod:`evaluate.cli` -- ``python -m evaluate [run|paper|list|learned|robustness|compare|ablation]``.
"""

from __future__ import annotations

from evaluate._name_clash import check_name_clash

check_name_clash()  # before anything else: Hugging Face's distribution ``evaluate`` claims this name too

from evaluate.engine.policies import ResolvedPolicy, resolve_policy  # noqa: E402
from evaluate.engine.runner import RunResult, RunSpec, check_identical_episodes, run, run_group  # noqa: E402
from evaluate.engine.tasks import run_many  # noqa: E402

__all__ = ["ResolvedPolicy", "RunResult", "RunSpec", "check_identical_episodes", "resolve_policy", "run",
           "run_group", "run_many"]
