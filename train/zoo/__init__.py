"""rl_zoo3 hyper-parameter files for ``ROVTrack-v0``, shipped as package data (``ppo.yml``, ``sac.yml``).

They are reached through :mod:`importlib.resources`, so they work from a clone and from an installed wheel
alike. ``python -m train.zoo ppo`` prints the path of ``ppo.yml`` for rl_zoo3's ``--conf-file``::

    python -m rl_zoo3.train --algo ppo --env ROVTrack-v0 --gym-packages rov_gym \\
        --conf-file "$(python -m train.zoo ppo)" --env-kwargs scenario:"'field'" duration:4.0 \\
        --seed 0 --num-threads 1 -f logs
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

#: The algorithms with a shipped hyper-parameter file.
ALGOS = ("ppo", "sac")


def config_text(algo: str) -> str:
    """The text of the shipped hyper-parameter file of ``algo`` (one of :data:`ALGOS`).

    Raises:
        ValueError: for an algorithm without a shipped file; the message lists :data:`ALGOS`.
    """
    return files(__name__).joinpath(_file_name(algo)).read_text(encoding="utf-8")


def config_file(algo: str) -> Path:
    """The path of the shipped hyper-parameter file of ``algo``, for rl_zoo3's ``--conf-file``.

    Raises:
        ValueError: for an algorithm without a shipped file; the message lists :data:`ALGOS`.
        RuntimeError: when the package is not installed as files on disk (e.g. imported from a zip archive),
            where a path cannot be given; :func:`config_text` still works there.
    """
    resource = files(__name__).joinpath(_file_name(algo))
    if not isinstance(resource, Path):
        raise RuntimeError(f"train.zoo is not installed as files on disk ({resource!r}); use config_text({algo!r})")
    return resource


def _file_name(algo: str) -> str:
    if not isinstance(algo, str) or algo.lower() not in ALGOS:
        raise ValueError(f"algo must be one of {list(ALGOS)} (a shipped rl_zoo3 file), got {algo!r}")
    return f"{algo.lower()}.yml"
