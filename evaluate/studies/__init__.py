"""The studies, each a set of runs with its own tables and report: the paper reproduction
(:mod:`~evaluate.studies.paper`, :mod:`~evaluate.studies.paper_report`), the robustness study
(:mod:`~evaluate.studies.robustness`, :mod:`~evaluate.studies.robustness_report`), the learned-baselines table
(:mod:`~evaluate.studies.learned`), a learned policy against its base (:mod:`~evaluate.studies.compare`), the
residual's ablation (:mod:`~evaluate.studies.ablation`) and where in an episode a policy's error lies
(:mod:`~evaluate.studies.error_windows`, validation seeds only)."""
