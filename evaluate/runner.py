"""Alias of :mod:`evaluate.engine.runner` for ``train/sweep.py`` until it imports the engine's path (see
``tests/test_architecture.py``: ``TRAIN_ALIASES``); nothing else may import it."""

from evaluate.engine.runner import RunSpec, run  # noqa: F401
