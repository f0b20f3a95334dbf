"""ROVTrack's top-level package ``evaluate`` and Hugging Face's distribution ``evaluate`` claim one name.

Two distributions that install the same top-level package into one environment overwrite each other's files
(whichever was installed last provides ``evaluate/__init__.py``; uninstalling either deletes files of the
other). :func:`check_name_clash` runs when ``evaluate`` is imported and when ``python -m evaluate`` /
``rovtrack-evaluate`` start, and refuses to run a mixture of the two with an error naming both distributions
and the fix: ROVTrack in a virtual environment of its own (docs: Getting started, "The name evaluate").
"""

from __future__ import annotations

import importlib.metadata
import os
from pathlib import Path

#: The distribution this package belongs to.
OWN_DISTRIBUTION = "rovtrack"
#: The name of the other distribution that installs a top-level ``evaluate`` (Hugging Face's metrics library).
CLASHING_DISTRIBUTION = "evaluate"
#: Set to ``1`` to run beside it anyway, e.g. from a source checkout whose ``evaluate`` shadows the installed one.
IGNORE_VARIABLE = "ROVTRACK_IGNORE_EVALUATE_CLASH"
DOCS = "docs/getting-started.md#the-name-evaluate"


class EvaluateNameClashError(ImportError):
    """Another distribution named ``evaluate`` is installed where ROVTrack's ``evaluate`` runs."""


def clashing_distribution() -> importlib.metadata.Distribution | None:
    """The installed distribution named ``evaluate`` visible on ``sys.path``, or ``None``."""
    try:
        return importlib.metadata.distribution(CLASHING_DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        return None


def clash_message(dist: importlib.metadata.Distribution) -> str:
    """The error text naming both distributions, where each is, and the fix."""
    summary = (dist.metadata.get("Summary") or "").strip() or "no summary"
    location = Path(str(dist.locate_file("")))
    here = Path(__file__).resolve().parent
    return (f"the package 'evaluate' is claimed by two distributions in this environment: {OWN_DISTRIBUTION!r} "
            f"(ROVTrack's evaluation package, imported from {here}) and {CLASHING_DISTRIBUTION!r} {dist.version} "
            f"({summary}; installed in {location}; Hugging Face's metrics library has this name). They overwrite "
            f"each other's files. Install ROVTrack in a virtual environment of its own (python -m venv "
            f"~/.venvs/rovtrack, then ~/.venvs/rovtrack/bin/pip install <ROVTrack's source directory or wheel>) and "
            f"Hugging Face's evaluate in another; where both are installed already, remove both (pip uninstall "
            f"evaluate rovtrack) and reinstall ROVTrack alone ({DOCS}). To run anyway, set {IGNORE_VARIABLE}=1.")


def check_name_clash() -> None:
    """Raise :class:`EvaluateNameClashError` when a distribution named ``evaluate`` is installed here.

    Raises:
        EvaluateNameClashError: naming both distributions and the fix, unless ``ROVTRACK_IGNORE_EVALUATE_CLASH=1``.
    """
    if os.environ.get(IGNORE_VARIABLE) == "1":
        return
    dist = clashing_distribution()
    if dist is not None:
        raise EvaluateNameClashError(clash_message(dist))
