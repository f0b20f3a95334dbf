"""Provenance of a results or training directory: package versions, git revision, command line, machine.

The one place that records what made a result; ``evaluate``'s outputs, the robustness study, ``train`` and
its sweeps all call :func:`provenance` (or its parts).
"""

from __future__ import annotations

import importlib
import os
import platform
import subprocess
import sys
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

#: Distribution name -> import name of the packages whose versions are recorded when importable.
PACKAGES = {"numpy": "numpy", "scipy": "scipy", "gymnasium": "gymnasium", "numba": "numba",
            "stable_baselines3": "stable_baselines3", "torch": "torch", "ray": "ray"}


def package_versions(packages: Sequence[str] | None = None) -> dict[str, str]:
    """``rovtrack``, ``python``, ``platform`` and the version of each package of :data:`PACKAGES` that is
    *already imported* or (for those named in ``packages``) importable. Importing torch or Ray only to read
    their versions costs seconds, so a package the run never loaded is left out unless asked for."""
    import rov_gym

    info = {"rovtrack": rov_gym.__version__, "python": sys.version.split()[0], "platform": platform.platform()}
    wanted = set(packages or ())
    for key, mod_name in PACKAGES.items():
        mod = sys.modules.get(mod_name)
        if mod is None and key in wanted:
            try:
                mod = importlib.import_module(mod_name)
            except ImportError:
                continue
        if mod is not None and hasattr(mod, "__version__"):
            info[key] = str(mod.__version__)
    return info


def git_revision(path: Path | None = None) -> dict[str, Any] | None:
    """``{"commit": sha, "dirty": bool}`` of the repository holding this package, or ``None``."""
    root = Path(path or Path(__file__).resolve().parents[1])
    try:
        sha = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=10, check=True).stdout.strip()
        status = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=10, check=True).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": sha, "dirty": bool(status.strip())} if sha else None


def machine_info() -> dict[str, Any]:
    """CPU count, platform and processor of this machine."""
    return {"cpus": os.cpu_count(), "platform": platform.platform(), "processor": platform.processor()}


def provenance(command: Sequence[str] | None = None, packages: Sequence[str] | None = None) -> dict[str, Any]:
    """Everything that identifies the code and machine behind a result: ``command`` (as one string and as
    ``argv``), ``created_utc``, ``versions`` (:func:`package_versions`), ``git`` and ``machine``."""
    out: dict[str, Any] = {}
    if command is not None:
        out["command"] = " ".join(command)
        out["argv"] = list(command)
    out.update({"created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
                "versions": package_versions(packages), "git": git_revision(), "machine": machine_info()})
    return out
