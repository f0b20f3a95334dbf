"""The engine: policy specs to policies (:mod:`~evaluate.engine.policies`), one batched run
(:mod:`~evaluate.engine.runner`), the task plan and its local (:mod:`~evaluate.engine.tasks`) and Ray
(:mod:`~evaluate.engine.ray_backend`) executors, and the provenance of a run (:mod:`~evaluate.engine.provenance`).

It imports :mod:`evaluate.metrics` and nothing else of :mod:`evaluate` (``tests/test_architecture.py``).
"""
