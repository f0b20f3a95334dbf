"""The episodes of an evaluation as tasks, and the one local executor.

The unit of work is a *task*: a few (:class:`~evaluate.engine.runner.RunSpec`, seed batch) parts of runs that
:func:`evaluate.engine.runner.plan_groups` steps in lockstep with one policy instance (same policy spec, step count
and controller view of the environment). :func:`plan_tasks` cuts the runs into tasks, :func:`execute_task`
runs one (:func:`evaluate.engine.runner.run_group` on its parts, in any process), :func:`merge_results` merges the
tasks' results per run in the order of the run's seeds, de-duplicated by ``(run key, seed)`` and checked to
hold every requested seed exactly once. Every random draw of an episode comes from its seed and the
simulation and controllers are row-independent, so the metrics do not depend on how the seeds are batched.

:func:`run_many` executes a task plan in this process or in a pool of spawned processes, with one progress
bar over control steps; :mod:`evaluate.engine.ray_backend` executes the same plan as Ray tasks.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import time
import traceback
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from evaluate.engine.runner import (
    MEMORY_BUDGET,
    RunError,
    RunResult,
    RunSpec,
    episode_record_bytes,
    merge_parts,
    plan_groups,
    run_group,
)

#: Default number of batches per CPU and per lockstep group when the batches are split for several workers.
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
    """Memory of one episode's full-rate records (as :func:`evaluate.engine.runner._batches` counts it)."""
    return episode_record_bytes(spec.built_scenario.n_steps)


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

    Specs are first grouped as :func:`evaluate.engine.runner.plan_groups` does. In a group, each spec's seeds are cut
    into batches of at most ``batch_size`` episodes and consecutive batches are packed into tasks of at most
    ``batch_size`` episodes (so small runs of one group still share a policy instance). ``batch_size`` is capped
    by ``memory_budget`` (full-rate records of one task). By default a group is one task on one CPU; on
    ``n_cpus > 1`` each group is cut into ``k = ceil(BATCHES_PER_CPU * n_cpus / n_groups)`` batches, so that the
    whole plan holds about :data:`BATCHES_PER_CPU` tasks per CPU (load balance) and no more (a batch of fewer
    episodes costs the same ``predict`` calls per step as a large one).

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
    groups = plan_groups(specs, share)
    cuts = 1 if n_cpus <= 1 else math.ceil(BATCHES_PER_CPU * n_cpus / len(groups))
    for group in groups:
        total = sum(len(seeds[i]) for i in group)
        cap = max(1, int(memory_budget // episode_bytes(specs[group[0]])))
        if batch_size is not None:
            size = int(batch_size)
        else:
            size = math.ceil(total / cuts)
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
# executing one task (in any process), merging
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
    """Run one task: the parts (spec, seeds) in lockstep with :func:`evaluate.engine.runner.run_group`.

    ``hook(task_index, event)`` (e.g. the tests' fault injection) is called with ``"start"`` before the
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
        merged = merge_parts([dataclasses.replace(parts[0]), *parts[1:]])  # _merge writes into its first part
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


def merge_with_stats(specs: Any, tasks: Any, results: dict, stats: dict | None, t0: float, **extra: Any) -> Any:
    """:func:`merge_results`, recording the merge's bookkeeping, wall time and batch sizes in ``stats``."""
    merged, info = merge_results(specs, tasks, results)
    if stats is not None:
        stats.update(info)
        stats.update({**extra, "wall_time_s": time.perf_counter() - t0,
                      "batch_sizes": sorted({t.n_episodes for t in tasks})})
    return merged


def describe_task(task: Task, specs: Sequence[RunSpec]) -> str:
    parts = [f"{specs[i].key} seeds {seeds[0]}..{seeds[-1]} ({len(seeds)})" for i, seeds in task.parts]
    return f"task {task.index} [" + "; ".join(parts) + "]"


# --------------------------------------------------------------------------------------------------
# the local executor
# --------------------------------------------------------------------------------------------------
_COUNTER: Any = None


#: Environment variables that fix the BLAS thread count of a process when it loads NumPy.
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def single_threaded_blas_children() -> Iterator[None]:
    """Processes spawned inside this block load NumPy with one BLAS thread each (their parent is unchanged).

    Each worker already owns a core; a second BLAS thread per worker only oversubscribes them. Measured on 2
    cores with two processes busy: a 50-env float32 actor took 0.5 ms per call with one BLAS thread, 1.8-16 ms
    with OpenBLAS's default of one per core.
    """
    saved = {k: os.environ.get(k) for k in BLAS_THREAD_VARIABLES}
    os.environ.update({k: "1" for k in BLAS_THREAD_VARIABLES})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _init_worker(counter: Any) -> None:
    global _COUNTER
    _COUNTER = counter


def _count(n: int) -> None:
    with _COUNTER.get_lock():
        _COUNTER.value += n


def _pool_task(parts: list[tuple[RunSpec, list[int]]], share: bool, task_index: int, threads: int | None
               ) -> tuple[int, list[RunResult] | None, str | None]:
    try:
        return task_index, execute_task(parts, share=share, task_index=task_index, threads=threads,
                                        progress=_count), None
    except Exception as exc:  # noqa: BLE001 - reported by the parent with the task's runs
        return task_index, None, f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"


def expected_steps(spec: RunSpec) -> int:
    """Control steps of a spec's episodes if none diverges (the progress bar's total)."""
    return spec.built_scenario.n_steps * len(spec.seeds)


def run_many(specs: Sequence[RunSpec], workers: int = 1, progress: bool = True, desc: str = "evaluate",
             share: bool = True, batch_size: int | None = None, stats: dict[str, Any] | None = None
             ) -> list[RunResult]:
    """Run every spec on this machine; results in the order of ``specs``.

    The task plan is :func:`plan_tasks` (``batch_size=None``: each lockstep group is one task within the
    memory budget when it runs in this process; about :data:`BATCHES_PER_CPU` tasks per worker otherwise).
    ``workers > 1`` runs the tasks in that many spawned processes (one numba thread each), longest first.
    One tqdm bar counts the control steps of all of them. ``stats``, if given, receives the
    merge's bookkeeping (:func:`merge_results`), the wall time and the batch sizes.
    """
    from tqdm.auto import tqdm

    specs = list(specs)
    t0 = time.perf_counter()
    workers = max(1, int(workers))
    tasks = plan_tasks(specs, batch_size, share, n_cpus=workers)
    if workers > 1 and len(tasks) == 1:
        workers = 1
    bar = tqdm(total=sum(expected_steps(s) for s in specs), desc=desc, unit="step", unit_scale=True,
               disable=not progress, smoothing=0.1, dynamic_ncols=True)
    results: dict[int, list[RunResult]] = {}
    try:
        if workers == 1:
            for t in tasks:
                bar.set_postfix_str(specs[t.parts[0][0]].key, refresh=False)
                results[t.index] = execute_task([(specs[i], s) for i, s in t.parts], share=share,
                                                task_index=t.index, progress=bar.update)
        else:
            import multiprocessing as mp

            ctx = mp.get_context("spawn")
            counter = ctx.Value("q", 0)
            by_index = {t.index: t for t in tasks}
            # longest tasks first (steps x episodes), so that the pool ends together
            order = sorted(tasks, key=lambda t: -t.n_episodes * episode_bytes(specs[t.parts[0][0]]))
            with single_threaded_blas_children():
                pool = ctx.Pool(min(workers, len(tasks)), initializer=_init_worker, initargs=(counter,))
            with pool:
                pending = [pool.apply_async(_pool_task, ([(specs[i], s) for i, s in t.parts], share, t.index, 1))
                           for t in order]
                shown = 0
                while pending:
                    time.sleep(0.2)
                    for ar in [a for a in pending if a.ready()]:
                        pending.remove(ar)
                        index, res, err = ar.get()
                        if err is not None:
                            pool.terminate()
                            raise RunError(f"{describe_task(by_index[index], specs)}: {err}")
                        results[index] = res
                    value = counter.value
                    bar.update(value - shown)
                    shown = value
    finally:
        bar.close()
    return merge_with_stats(specs, tasks, results, stats, t0, backend="local", workers=workers)
