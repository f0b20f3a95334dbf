"""Alias of :mod:`evaluate.engine.policies` for ``train/sweep.py`` until it imports the engine's path (see
``tests/test_architecture.py``: ``TRAIN_ALIASES``); nothing else may import it."""

from evaluate.engine.policies import parse_value, split_top_level  # noqa: F401
