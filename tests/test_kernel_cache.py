"""numba's cache of kernels that inline another module's kernels is dropped when that module's source changes."""

from __future__ import annotations

import importlib

from rov_gym.kernel_cache import drop_stale_cache, numba_cache_dir


def _fake_cache(tmp_path):
    module, dependency = tmp_path / "inliner.py", tmp_path / "inlined.py"
    module.write_text("x = 1\n")
    dependency.write_text("y = 1\n")
    cache_dir = numba_cache_dir(str(module))
    assert cache_dir is not None
    cached = [cache_dir / "inliner.step-10.py311.nbi", cache_dir / "inliner.step-10.py311.1.nbc"]
    other = cache_dir / "other.step-10.py311.nbi"
    for path in [*cached, other]:
        path.write_text("")
    return module, dependency, cached, other


def test_a_module_cached_with_other_sources_of_what_it_inlines_loses_its_cache(tmp_path):
    module, dependency, cached, other = _fake_cache(tmp_path)
    assert drop_stale_cache(str(module), [str(dependency)])  # no record of the sources: dropped
    assert not any(p.exists() for p in cached) and other.exists()
    for path in cached:
        path.write_text("")
    assert not drop_stale_cache(str(module), [str(dependency)])  # the same sources: kept
    assert all(p.exists() for p in cached)
    dependency.write_text("y = 2\n")
    assert drop_stale_cache(str(module), [str(dependency)])  # the inlined source changed: dropped
    assert not any(p.exists() for p in cached) and other.exists()


def test_the_kernels_that_inline_the_vehicle_step_record_its_source():
    for name in ("rov_gym._ocean_kernels", "agents._kernels"):
        module = importlib.import_module(name)
        cache_dir = numba_cache_dir(module.__file__)
        stem = module.__name__.rsplit(".", 1)[1]
        assert len(list(cache_dir.glob(f"{stem}.inlines-*"))) == 1, name


def test_the_recorded_source_is_the_vehicle_kernels_file():
    from pathlib import Path

    import rov_gym._kernels
    from rov_gym.kernel_cache import VEHICLE_KERNELS_SOURCE

    assert Path(VEHICLE_KERNELS_SOURCE).resolve() == Path(rov_gym._kernels.__file__).resolve()
