"""Alias of :mod:`evaluate.engine.provenance` for ``train/cli.py`` and ``train/sweep.py`` until they import the
engine's path (see ``tests/test_architecture.py``: ``TRAIN_ALIASES``); nothing else may import it."""

from evaluate.engine.provenance import git_revision, package_versions  # noqa: F401
