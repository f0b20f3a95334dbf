"""Run an evaluation's task plan (:mod:`evaluate.engine.tasks`) as Ray tasks on any cluster.

The Ray backend gives the local backend's numbers bit for bit (``tests/test_ray.py`` checks it): both execute
the same :func:`~evaluate.engine.tasks.plan_tasks` plan with :func:`~evaluate.engine.tasks.execute_task` and
merge it with :func:`~evaluate.engine.tasks.merge_results`.

* :func:`run_many_ray` -- the tasks as Ray tasks on the cluster ``ray.init(address=...)`` reaches (a local one
  started for the call by default, stopped after it), ``max_retries`` retries of a task whose worker died or
  that raised (``retry_exceptions=True``), one tqdm bar over completed batches.
* :func:`run_specs` -- the local executor (:func:`evaluate.engine.tasks.run_many`) or Ray, by name
  (``backend="local" | "ray"``); :func:`evaluate.cli_common.add_backend_arguments` adds the command-line
  options.

On a remote cluster every node needs the project installed (``pip install "rovtrack[ray]"``) or shipped with
``init_kwargs={"runtime_env": {"py_modules": [...]}}``.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from typing import Any

from evaluate.engine.runner import RunError, RunResult, RunSpec
from evaluate.engine.tasks import describe_task, execute_task, merge_with_stats, plan_tasks, run_many

BACKENDS = ("local", "ray")
#: Default retries of a failed Ray task (worker crash or exception).
DEFAULT_MAX_RETRIES = 3


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise RuntimeError('the Ray backend needs Ray: pip install "rovtrack[ray]" (or "ray[tune]")') from exc
    return ray


def connect(address: str | None = None, num_cpus: int | None = None, **init_kwargs: Any) -> bool:
    """Connect to Ray: an already initialised session is used as is; otherwise ``ray.init(address=...)``
    (``None``: the ``RAY_ADDRESS`` environment variable or a new local cluster with ``num_cpus`` CPUs,
    default all). Returns whether this call started the session (then the caller shuts it down)."""
    ray = _import_ray()
    if ray.is_initialized():
        return False
    kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": True, **init_kwargs}
    if address in (None, "", "local") and num_cpus is not None:
        kwargs["num_cpus"] = int(num_cpus)
    ray.init(address=None if address in ("", "local") else address, **kwargs)
    return True


def cluster_cpus() -> int:
    ray = _import_ray()
    return max(1, int(ray.cluster_resources().get("CPU", 1)))


def _ray_task(parts: list[tuple[RunSpec, list[int]]], share: bool, task_index: int,
              hook: Callable[[int, str], None] | None, threads: int | None) -> list[RunResult]:
    return execute_task(parts, share=share, task_index=task_index, hook=hook, threads=threads)


def run_many_ray(specs: Sequence[RunSpec], *, address: str | None = None, batch_size: int | None = None,
                 max_retries: int = DEFAULT_MAX_RETRIES, progress: bool = True, desc: str = "evaluate[ray]",
                 share: bool = True, cpus_per_task: float = 1.0, num_cpus: int | None = None,
                 task_hook: Callable[[int, str], None] | None = None, init_kwargs: dict[str, Any] | None = None,
                 stats: dict[str, Any] | None = None) -> list[RunResult]:
    """Run every spec as Ray tasks (see the module docstring); results in the order of ``specs``.

    Args:
        address: ``ray.init`` address (``None``: ``RAY_ADDRESS`` or a new local cluster, shut down afterwards).
        batch_size: Episodes per task (default: see :func:`plan_tasks`, with the cluster's CPU count).
        max_retries: Retries of a task whose worker died or that raised.
        cpus_per_task: Ray CPUs reserved per task (numba's threads in the task follow it).
        num_cpus: CPUs of a new local cluster (default: all of this machine).
        task_hook: ``hook(task_index, event)`` passed to :func:`execute_task` (the tests inject faults with it).
        stats: If given, filled with ``tasks``, ``episodes``, ``duplicates_dropped``, ``cluster_cpus``,
            ``batch_sizes`` and ``wall_time_s``.

    Raises:
        RunError: a task still failed after ``max_retries`` retries (the message names its runs and seeds).
    """
    from tqdm.auto import tqdm

    specs = list(specs)
    t0 = time.perf_counter()
    started = connect(address, num_cpus, **(init_kwargs or {}))
    ray = _import_ray()
    try:
        cpus = cluster_cpus()
        tasks = plan_tasks(specs, batch_size, share, n_cpus=int(max(1, cpus // max(cpus_per_task, 1e-9))))
        remote = ray.remote(_ray_task).options(num_cpus=cpus_per_task, max_retries=int(max_retries),
                                               retry_exceptions=True)
        threads = max(1, int(math.floor(cpus_per_task)))
        refs = {}
        for t in tasks:
            parts = [(specs[i], seeds) for i, seeds in t.parts]
            refs[remote.remote(parts, share, t.index, task_hook, threads)] = t
        results: dict[int, list[RunResult]] = {}
        bar = tqdm(total=len(tasks), desc=desc, unit="batch", disable=not progress, dynamic_ncols=True)
        done_episodes = 0
        pending = list(refs)
        try:
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                for ref in ready:
                    task = refs[ref]
                    try:
                        res = ray.get(ref)
                    except Exception as exc:  # noqa: BLE001 - RayTaskError, WorkerCrashedError, ...
                        for p in pending:
                            ray.cancel(p, force=True)
                        raise RunError(f"{describe_task(task, specs)} failed after {max_retries} retries: "
                                       f"{type(exc).__name__}: {exc}") from exc
                    if task.index in results:  # a second copy of a task's result: keep the first
                        continue
                    results[task.index] = res
                    done_episodes += task.n_episodes
                    bar.set_postfix_str(f"{done_episodes} episodes", refresh=False)
                    bar.update(1)
        finally:
            bar.close()
        return merge_with_stats(specs, tasks, results, stats, t0, backend="ray", cluster_cpus=cpus)
    finally:
        if started:
            ray.shutdown()


# --------------------------------------------------------------------------------------------------
# dispatch
# --------------------------------------------------------------------------------------------------
def run_specs(specs: Sequence[RunSpec], backend: str = "local", *, workers: int | None = None,
              address: str | None = None, batch_size: int | None = None, max_retries: int = DEFAULT_MAX_RETRIES,
              progress: bool = True, desc: str = "evaluate", share: bool = True,
              stats: dict[str, Any] | None = None, **ray_kwargs: Any) -> list[RunResult]:
    """Run the specs with the ``"local"`` (:func:`evaluate.engine.tasks.run_many`) or ``"ray"`` (:func:`run_many_ray`)
    backend."""
    if backend == "ray":
        return run_many_ray(specs, address=address, batch_size=batch_size, max_retries=max_retries,
                            progress=progress, desc=f"{desc}[ray]", share=share, stats=stats, **ray_kwargs)
    if backend == "local":
        w = workers if workers is not None else min(2, os.cpu_count() or 1)
        return run_many(specs, workers=w, batch_size=batch_size, progress=progress, desc=desc, share=share,
                        stats=stats)
    raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
