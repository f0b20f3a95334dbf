"""Alias of :mod:`evaluate.engine.ray_backend` for ``train/sweep.py`` until it imports the engine's path (see
``tests/test_architecture.py``: ``TRAIN_ALIASES``); nothing else may import it."""

from evaluate.engine.ray_backend import connect  # noqa: F401
