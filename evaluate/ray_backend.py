"""Run an evaluation's episodes as batches of seeds, locally or as Ray tasks on any cluster.

The unit of work is a *task*: a few (:class:`~evaluate.runner.RunSpec`, seed batch) parts of runs that
:func:`evaluate.runner.plan_groups` would step in lockstep with one policy instance (same policy spec, step
count and controller view of the environment). A task is executed by :func:`execute_task`, which is
:func:`evaluate.runner.run_group` on the parts; the results of all tasks are merged per run in the order of the
run's seeds (:func:`merge_results`), de-duplicated by ``(run key, seed)`` and checked to hold every requested
seed exactly once. Every random draw of an episode comes from its seed and the simulation and controllers are
row-independent, so the metrics do not depend on how the seeds are batched: the Ray backend gives the local
backend's numbers bit for bit (``tests/test_ray.py`` checks it).

* :func:`run_many_ray` -- the tasks as Ray tasks on the cluster ``ray.init(address=...)`` reaches (a local one
  started for the call by default, stopped after it), ``max_retries`` retries of a task whose worker died or
  that raised (``retry_exceptions=True``), one tqdm bar over completed batches.
* :func:`run_many_tasks` -- the same task plan in this process or a pool of spawned processes (bounded memory
  per process: the runner's :func:`~evaluate.runner.run_many` runs a whole lockstep group at once).
* :func:`run_specs` -- either, by name (``backend="local" | "ray"``); :func:`add_backend_arguments` adds the
  command-line options.

On a remote cluster every node needs the project installed (``pip install "rovtrack[ray]"``) or shipped with
``init_kwargs={"runtime_env": {"py_modules": [...]}}``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from evaluate.runner import MEMORY_BUDGET, RunError, RunResult, RunSpec, _merge, plan_groups, run_group

BACKENDS = ("local", "ray")
#: Default retries of a failed Ray task (worker crash or exception).
DEFAULT_MAX_RETRIES = 3
#: Default number of batches per CPU and per lockstep group when no batch size is given.
BATCHES_PER_CPU = 4


@dataclass
class Task:
    """One batch: ``parts`` are ``(index of the spec, seeds)``; all parts run in lockstep."""

    index: int
    parts: list[tuple[int, list[int]]]

    @property
    def n_episodes(self) -> int:
        return sum(len(s) for _, s in self.parts)


# --------------------------------------------------------------------------------------------------
# planning
# --------------------------------------------------------------------------------------------------
def episode_bytes(spec: RunSpec) -> int:
    """Memory of one episode's full-rate records (as :func:`evaluate.runner._batches` counts it)."""
    from rov_gym import get_scenario

    n_steps = get_scenario(spec.scenario, **dict(spec.overrides)).n_steps
    return 4 * (n_steps + 1) * 6 * 8 + 2 * (n_steps + 1)


def _check_seeds(spec: RunSpec) -> list[int]:
    seeds = [int(s) for s in spec.seeds]
    if not seeds:
        raise ValueError(f"{spec.key}: a run needs at least one seed")
    dup = sorted(s for s, c in Counter(seeds).items() if c > 1)
    if dup:
        raise ValueError(f"{spec.key}: seeds given more than once ({dup[:5]}): the batched backends identify an "
                         "episode by (run, seed)")
    return seeds


def plan_tasks(specs: Sequence[RunSpec], batch_size: int | None = None, share: bool = True, n_cpus: int = 1,
               memory_budget: float = MEMORY_BUDGET) -> list[Task]:
    """Split the specs' episodes into tasks.

    Specs are first grouped as :func:`evaluate.runner.plan_groups` does. In a group, each spec's seeds are cut
    into batches of at most ``batch_size`` episodes and consecutive batches are packed into tasks of at most
    ``batch_size`` episodes (so small runs of one group still share a policy instance). ``batch_size`` is capped
    by ``memory_budget`` (full-rate records of one task); by default it is the group's episode count divided by
    ``BATCHES_PER_CPU * n_cpus`` (rounded up).

    Raises:
        ValueError: for a spec without seeds or with a seed given twice, or ``batch_size < 1``.
    """
    if batch_size is not None and int(batch_size) < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    seeds = [_check_seeds(s) for s in specs]
    keys = [s.key for s in specs]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise ValueError(f"run keys must be unique (experiment/variant/label), got duplicates {dup}")
    tasks: list[Task] = []
    for group in plan_groups(specs, share):
        total = sum(len(seeds[i]) for i in group)
        cap = max(1, int(memory_budget // episode_bytes(specs[group[0]])))
        size = int(batch_size) if batch_size is not None else math.ceil(total / (BATCHES_PER_CPU * max(1, n_cpus)))
        size = max(1, min(size, cap))
        current: list[tuple[int, list[int]]] = []
        filled = 0
        for i in group:
            for a in range(0, len(seeds[i]), size):
                chunk = seeds[i][a:a + size]
                if current and filled + len(chunk) > size:
                    tasks.append(Task(len(tasks), current))
                    current, filled = [], 0
                current.append((i, chunk))
                filled += len(chunk)
        if current:
            tasks.append(Task(len(tasks), current))
    return tasks


# --------------------------------------------------------------------------------------------------
# executing one task (in any process)
# --------------------------------------------------------------------------------------------------
def _limit_threads(n: int | None) -> None:
    if not n:
        return
    try:
        import numba

        numba.set_num_threads(max(1, min(int(n), numba.config.NUMBA_NUM_THREADS)))
    except (ImportError, ValueError):  # pragma: no cover
        pass


def execute_task(parts: Sequence[tuple[RunSpec, Sequence[int]]], share: bool = True, task_index: int = 0,
                 hook: Callable[[int, str], None] | None = None, threads: int | None = None,
                 progress: Callable[[int], None] | None = None) -> list[RunResult]:
    """Run one task: the parts (spec, seeds) in lockstep with :func:`evaluate.runner.run_group`.

    ``hook(task_index, event)`` (a test aid, e.g. :class:`CrashOnce`) is called with ``"start"`` before the
    simulation and ``"progress"`` at each of the runner's progress reports (at the latest when the simulation
    has ended, before the metrics are computed). ``threads`` limits numba's threads in this process.
    """
    _limit_threads(threads)
    subspecs = [dataclasses.replace(spec, seeds=[int(s) for s in seeds]) for spec, seeds in parts]
    if hook is not None:
        hook(task_index, "start")

    def report(n: int) -> None:
        if hook is not None:
            hook(task_index, "progress")
        if progress is not None:
            progress(n)

    return run_group(subspecs, progress=report if (hook is not None or progress is not None) else None,
                     share=share)


@dataclass
class CrashOnce:
    """Fault injection for tests: kill the process running task ``task_index`` the first time it reaches ``when``.

    The first time, a marker file ``<marker_dir>/crashed-<task_index>`` is written and the process exits with
    ``os._exit(1)`` (as a worker killed by the OS); later attempts find the marker and run normally. With
    ``mode="raise"`` it raises ``RuntimeError`` instead. Every call is appended to ``<marker_dir>/calls.log``.
    """

    marker_dir: str
    task_index: int = 0
    when: str = "progress"
    mode: str = "exit"

    def __call__(self, task_index: int, event: str) -> None:
        d = Path(self.marker_dir)
        with (d / "calls.log").open("a") as f:
            f.write(f"{task_index} {event} {os.getpid()}\n")
        if task_index != self.task_index or event != self.when:
            return
        marker = d / f"crashed-{task_index}"
        if marker.exists():
            return
        marker.write_text(f"{os.getpid()}\n")
        if self.mode == "raise":
            raise RuntimeError(f"injected failure in task {task_index}")
        os._exit(1)


# --------------------------------------------------------------------------------------------------
# merging
# --------------------------------------------------------------------------------------------------
def _take_rows(res: RunResult, rows: np.ndarray) -> None:
    res.metrics = {k: np.asarray(v)[rows] for k, v in res.metrics.items()}
    res.series = {k: (v if k == "t" else np.asarray(v)[rows]) for k, v in res.series.items()}
    res.episodes = {k: np.asarray(v)[rows] for k, v in res.episodes.items()}
    res.fingerprints = [res.fingerprints[i] for i in rows]
    res.seeds = [res.seeds[i] for i in rows]


def merge_results(specs: Sequence[RunSpec], tasks: Sequence[Task], task_results: dict[int, list[RunResult]]
                  ) -> tuple[list[RunResult], dict[str, Any]]:
    """One :class:`RunResult` per spec from the tasks' results, in the order of each spec's seeds.

    Episodes are identified by ``(spec key, seed)``: a second copy (a task whose result arrived twice) is
    dropped, and every requested seed must be present exactly once in the result.

    Returns ``(results, stats)`` with ``stats = {"duplicates_dropped": n, "tasks": n, "episodes": n,
    "task_seconds": {experiment: summed task time}}`` (a merged result's ``wall_time`` sums its parts, which in
    a lockstep task overlap with the other runs of the task: add up ``task_seconds`` instead).

    Raises:
        RunError: a requested episode is missing, or a task returned an episode nobody asked for.
    """
    missing_tasks = [t.index for t in tasks if t.index not in task_results]
    if missing_tasks:
        raise RunError(f"no result for tasks {missing_tasks}")
    per_spec: dict[int, list[RunResult]] = {i: [] for i in range(len(specs))}
    for t in sorted(tasks, key=lambda t: t.index):
        res = task_results[t.index]
        if len(res) != len(t.parts):
            raise RunError(f"task {t.index} returned {len(res)} results for {len(t.parts)} parts")
        for (i, seeds), r in zip(t.parts, res, strict=True):
            if [int(s) for s in r.seeds] != [int(s) for s in seeds]:
                raise RunError(f"task {t.index}: {specs[i].key} returned seeds {r.seeds[:5]}..., asked {seeds[:5]}...")
            per_spec[i].append(r)
    # busy time of the tasks (a task's runs share its lockstep loop: the longest run's time is the task's)
    busy: dict[str, float] = {}
    for t in tasks:
        exp = specs[t.parts[0][0]].experiment
        busy[exp] = busy.get(exp, 0.0) + max(r.wall_time for r in task_results[t.index])
    out: list[RunResult] = []
    dropped = 0
    for i, spec in enumerate(specs):
        parts = per_spec[i]
        if not parts:
            raise RunError(f"{spec.key}: no episodes returned")
        steps = sum(p.steps for p in parts)
        wall = sum(p.wall_time for p in parts)
        merged = _merge([dataclasses.replace(parts[0]), *parts[1:]])  # _merge writes into its first part
        first: dict[tuple[str, int], int] = {}
        for row, s in enumerate(merged.seeds):
            if first.setdefault((spec.key, int(s)), row) != row:
                dropped += 1
        requested = [int(s) for s in spec.seeds]
        missing = [s for s in requested if (spec.key, s) not in first]
        extra = sorted({s for (_, s) in first} - set(requested))
        if missing or extra:
            raise RunError(f"{spec.key}: episodes missing for seeds {missing[:10]} / not requested {extra[:10]}")
        n_rows = len(merged.seeds)
        rows = np.array([first[(spec.key, s)] for s in requested], dtype=np.int64)
        if n_rows != len(rows) or not np.array_equal(rows, np.arange(n_rows)):
            _take_rows(merged, rows)
        merged.steps = int(round(steps * len(rows) / n_rows))
        merged.wall_time = wall
        merged.spec = spec
        counts = Counter(merged.seeds)
        assert merged.seeds == requested and all(c == 1 for c in counts.values()), spec.key
        for v in merged.metrics.values():
            assert np.shape(v)[0] == len(requested), spec.key
        out.append(merged)
    return out, {"duplicates_dropped": dropped, "tasks": len(tasks), "episodes": sum(len(s.seeds) for s in specs),
                 "task_seconds": {k: round(v, 2) for k, v in busy.items()}}


# --------------------------------------------------------------------------------------------------
# Ray
# --------------------------------------------------------------------------------------------------

def _merge_with_stats(specs: Any, tasks: Any, results: dict, stats: dict | None, t0: float, **extra: Any) -> Any:
    """:func:`merge_results`, recording the merge's bookkeeping, wall time and batch sizes in ``stats``."""
    merged, info = merge_results(specs, tasks, results)
    if stats is not None:
        stats.update(info)
        stats.update({**extra, "wall_time_s": time.perf_counter() - t0,
                      "batch_sizes": sorted({t.n_episodes for t in tasks})})
    return merged

def ray_available() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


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


def _describe(task: Task, specs: Sequence[RunSpec]) -> str:
    parts = [f"{specs[i].key} seeds {seeds[0]}..{seeds[-1]} ({len(seeds)})" for i, seeds in task.parts]
    return f"task {task.index} [" + "; ".join(parts) + "]"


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
        task_hook: Test aid passed to :func:`execute_task` (e.g. :class:`CrashOnce`).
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
                        raise RunError(f"{_describe(task, specs)} failed after {max_retries} retries: "
                                       f"{type(exc).__name__}: {exc}") from exc
                    if task.index in results:  # a second copy of a task's result: keep the first
                        continue
                    results[task.index] = res
                    done_episodes += task.n_episodes
                    bar.set_postfix_str(f"{done_episodes} episodes", refresh=False)
                    bar.update(1)
        finally:
            bar.close()
        return _merge_with_stats(specs, tasks, results, stats, t0, backend="ray", cluster_cpus=cpus)
    finally:
        if started:
            ray.shutdown()


# --------------------------------------------------------------------------------------------------
# the same task plan without Ray
# --------------------------------------------------------------------------------------------------
_COUNTER: Any = None


def _init_worker(counter: Any) -> None:
    global _COUNTER
    _COUNTER = counter


def _pool_task(parts: list[tuple[RunSpec, list[int]]], share: bool, task_index: int, threads: int | None
               ) -> tuple[int, list[RunResult] | None, str | None]:
    import traceback

    try:
        return task_index, execute_task(parts, share=share, task_index=task_index, threads=threads), None
    except Exception as exc:  # noqa: BLE001 - reported by the parent
        return task_index, None, f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"


def run_many_tasks(specs: Sequence[RunSpec], *, workers: int = 1, batch_size: int | None = None,
                   progress: bool = True, desc: str = "evaluate", share: bool = True,
                   stats: dict[str, Any] | None = None) -> list[RunResult]:
    """:func:`run_many_ray`'s task plan in this process (``workers <= 1``) or in ``workers`` spawned processes
    (each with one numba thread); one tqdm bar over completed batches; results in the order of ``specs``."""
    import multiprocessing as mp

    from tqdm.auto import tqdm

    specs = list(specs)
    t0 = time.perf_counter()
    workers = max(1, int(workers))
    tasks = plan_tasks(specs, batch_size, share, n_cpus=workers)
    results: dict[int, list[RunResult]] = {}
    bar = tqdm(total=len(tasks), desc=desc, unit="batch", disable=not progress, dynamic_ncols=True)
    done_episodes = 0
    try:
        if workers == 1 or len(tasks) == 1:
            for t in tasks:
                results[t.index] = execute_task([(specs[i], s) for i, s in t.parts], share=share,
                                                task_index=t.index)
                done_episodes += t.n_episodes
                bar.set_postfix_str(f"{done_episodes} episodes", refresh=False)
                bar.update(1)
        else:
            ctx = mp.get_context("spawn")
            # longest tasks first (steps x episodes), so that the pool ends together
            order = sorted(tasks, key=lambda t: -t.n_episodes * episode_bytes(specs[t.parts[0][0]]))
            with ctx.Pool(min(workers, len(tasks))) as pool:
                async_results = [pool.apply_async(_pool_task, ([(specs[i], s) for i, s in t.parts], share, t.index,
                                                               1)) for t in order]
                by_index = {t.index: t for t in tasks}
                pending = list(async_results)
                while pending:
                    time.sleep(0.2)
                    for ar in [a for a in pending if a.ready()]:
                        pending.remove(ar)
                        index, res, err = ar.get()
                        if err is not None:
                            pool.terminate()
                            raise RunError(f"{_describe(by_index[index], specs)}: {err}")
                        results[index] = res
                        done_episodes += by_index[index].n_episodes
                        bar.set_postfix_str(f"{done_episodes} episodes", refresh=False)
                        bar.update(1)
    finally:
        bar.close()
    return _merge_with_stats(specs, tasks, results, stats, t0, backend="local", workers=workers)


# --------------------------------------------------------------------------------------------------
# dispatch and command line
# --------------------------------------------------------------------------------------------------
def run_specs(specs: Sequence[RunSpec], backend: str = "local", *, workers: int | None = None,
              address: str | None = None, batch_size: int | None = None, max_retries: int = DEFAULT_MAX_RETRIES,
              progress: bool = True, desc: str = "evaluate", share: bool = True,
              stats: dict[str, Any] | None = None, **ray_kwargs: Any) -> list[RunResult]:
    """Run the specs with the ``"local"`` (:func:`run_many_tasks`) or ``"ray"`` (:func:`run_many_ray`) backend."""
    if backend == "ray":
        return run_many_ray(specs, address=address, batch_size=batch_size, max_retries=max_retries,
                            progress=progress, desc=f"{desc}[ray]", share=share, stats=stats, **ray_kwargs)
    if backend == "local":
        w = workers if workers is not None else min(2, os.cpu_count() or 1)
        return run_many_tasks(specs, workers=w, batch_size=batch_size, progress=progress, desc=desc, share=share,
                              stats=stats)
    raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")


def add_backend_arguments(p: argparse.ArgumentParser) -> None:
    """``--backend``, ``--ray-address``, ``--batch-size``, ``--max-retries`` (read by :func:`backend_kwargs`)."""
    p.add_argument("--backend", choices=BACKENDS, default="local",
                   help="local: worker processes on this machine; ray: Ray tasks on the cluster ray.init reaches")
    p.add_argument("--ray-address", default=None,
                   help="Ray cluster address (default: $RAY_ADDRESS, else a local cluster started for the run)")
    p.add_argument("--batch-size", type=int, default=None,
                   help="episodes per batch/task (default: about 4 batches per CPU per group, within memory)")
    p.add_argument("--max-retries", type=int, default=DEFAULT_MAX_RETRIES,
                   help=f"retries of a failed Ray task (default {DEFAULT_MAX_RETRIES})")


def backend_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """The :func:`run_specs` keyword arguments of :func:`add_backend_arguments`' options."""
    return {"backend": args.backend, "address": args.ray_address, "batch_size": args.batch_size,
            "max_retries": args.max_retries}
