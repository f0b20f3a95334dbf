"""numba's on-disk cache of kernels that inline the kernels of another module.

numba keys a cached function by its own source file: a kernel that inlines a function of another module keeps
its compiled code when only that other module changes (``rov_gym._ocean_kernels`` inlines the vehicle step of
``rov_gym._kernels``, ``agents._kernels`` its kinematics). :func:`drop_stale_cache`, called by such a module
before it defines its kernels, deletes the module's cached functions when the sources it inlines differ from
those it was cached with, so that an edited or updated ``rov_gym._kernels`` never runs beside stale copies of
itself.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path

#: The source of the vehicle's compiled kernels (``rov_gym._kernels``), which ``rov_gym._ocean_kernels`` and
#: ``agents._kernels`` inline.
VEHICLE_KERNELS_SOURCE = str(Path(__file__).with_name("_kernels.py"))


def numba_cache_dir(module_file: str) -> Path | None:
    """The directory in which numba caches the functions of ``module_file`` (its own search order), or ``None``."""
    try:
        from numba.core.caching import CacheImpl

        def probe() -> None:  # any function of the file: the locators need one
            pass

        for locator_class in CacheImpl._locator_classes:
            locator = locator_class.from_function(probe, module_file)
            if locator is not None:
                return Path(locator.get_cache_path())
    except (ImportError, AttributeError, TypeError, OSError):  # a numba without these locators: no cache guard
        return None
    return None


def drop_stale_cache(module_file: str, dependencies: Sequence[str]) -> bool:
    """Delete numba's cached functions of ``module_file`` unless they were cached with these ``dependencies``'
    sources (a marker file named by their hash records which); returns whether anything was deleted."""
    cache_dir = numba_cache_dir(module_file)
    if cache_dir is None:
        return False
    digest = hashlib.sha256(b"".join(Path(d).read_bytes() for d in dependencies)).hexdigest()[:16]
    stem = Path(module_file).stem
    marker = cache_dir / f"{stem}.inlines-{digest}"
    if marker.exists():
        return False
    stale = list(cache_dir.glob(f"{stem}.*.nbi")) + list(cache_dir.glob(f"{stem}.*.nbc"))
    for path in [*stale, *cache_dir.glob(f"{stem}.inlines-*")]:
        path.unlink(missing_ok=True)
    try:
        marker.touch()
    except OSError:
        pass
    return bool(stale)
