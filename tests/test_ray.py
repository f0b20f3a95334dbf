"""The Ray backend and the Tune sweep on a local two-worker Ray cluster started by the test module.

* the Ray backend gives exactly the local backend's metrics, series and episode fingerprints for the same seeds;
* a task whose worker is killed mid-run (``os._exit(1)`` or ``SIGKILL``, once, tracked by a marker file) is retried
  and the merged table holds every episode exactly once, equal to a clean run; without retries the failure is
  reported with the run and its seeds;
* the robustness command runs end to end on the Ray backend (tiny grid);
* ``python -m train.sweep`` completes a tiny 2-trial sweep and picks a best trial on held-out seeds.
"""

from __future__ import annotations

import json
from collections import Counter

import numpy as np
import pytest

ray = pytest.importorskip("ray", reason="ray is not installed (pip install 'rovtrack[ray]')")

import fault_injection  # noqa: E402
from fault_injection import CrashOnce  # noqa: E402
from ray import cloudpickle  # noqa: E402

from evaluate.engine.ray_backend import run_many_ray  # noqa: E402
from evaluate.engine.runner import RunError, RunSpec  # noqa: E402
from evaluate.engine.tasks import merge_results, plan_tasks, run_many  # noqa: E402

cloudpickle.register_pickle_by_value(fault_injection)  # Ray's workers do not import tests/

SEEDS = list(range(100_000, 100_006))
SHORT = {"duration": 0.5}


@pytest.fixture(scope="module")
def cluster():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()


def specs() -> list[RunSpec]:
    out = [RunSpec("field", p, seeds=SEEDS, overrides=SHORT, variant="field") for p in ("M1", "M4")]
    out.append(RunSpec("field", {"name": "agents.residual:ResidualPolicy", "label": "M4+residual"}, seeds=SEEDS,
                       overrides=SHORT, variant="field"))
    out.append(RunSpec("paper-example-2", "M4", seeds=[0], overrides={"duration": 0.2}))
    return out


def assert_same(a, b) -> None:
    assert [r.key for r in a] == [r.key for r in b]
    for x, y in zip(a, b, strict=True):
        assert x.seeds == y.seeds and x.fingerprints == y.fingerprints, x.key
        assert set(x.metrics) == set(y.metrics), x.key
        for k in x.metrics:
            assert np.array_equal(np.asarray(x.metrics[k]), np.asarray(y.metrics[k]), equal_nan=True), (x.key, k)
        for k in x.series:
            assert np.array_equal(x.series[k], y.series[k]), (x.key, k)
        for k in x.episodes:
            assert np.array_equal(x.episodes[k], y.episodes[k]), (x.key, k)


@pytest.fixture(scope="module")
def local_results():
    return run_many(specs(), workers=1, progress=False)


def test_plan_tasks_covers_every_episode_once():
    sp = specs()
    tasks = plan_tasks(sp, batch_size=4)
    got = Counter((sp[i].key, s) for t in tasks for i, seeds in t.parts for s in seeds)
    want = Counter((s.key, seed) for s in sp for seed in s.seeds)
    assert got == want and max(t.n_episodes for t in tasks) <= 4
    with pytest.raises(ValueError, match="more than once"):
        plan_tasks([RunSpec("field", "M4", seeds=[1, 2, 1], overrides=SHORT)])


def test_merge_drops_a_duplicate_and_refuses_a_missing_episode(local_results):
    sp = specs()[:1]
    tasks = plan_tasks(sp, batch_size=2)
    res = {t.index: run_many([RunSpec(sp[0].scenario, sp[0].policy, seeds=t.parts[0][1], overrides=SHORT,
                                            variant="field")], progress=False, workers=1) for t in tasks}
    dup_tasks = [*tasks, type(tasks[0])(len(tasks), tasks[0].parts)]  # task 0's episodes delivered twice
    res[len(tasks)] = res[0]
    merged, info = merge_results(sp, dup_tasks, res)
    assert info["duplicates_dropped"] == 2 and merged[0].seeds == SEEDS
    assert_same(merged, local_results[:1])
    with pytest.raises(RunError, match="no result"):
        merge_results(sp, tasks, {k: v for k, v in res.items() if k != 1})


def test_ray_backend_equals_local_backend(cluster, local_results):
    stats = {}
    got = run_many_ray(specs(), batch_size=4, progress=False, stats=stats)
    assert stats["tasks"] >= 4 and stats["cluster_cpus"] == 2 and stats["duplicates_dropped"] == 0
    assert_same(got, local_results)
    # the same task plan without Ray, in two spawned processes
    assert_same(run_many(specs(), workers=2, batch_size=3, progress=False), local_results)


def test_killed_task_is_retried_and_every_episode_is_kept_once(cluster, local_results, tmp_path):
    hook = CrashOnce(str(tmp_path), task_index=1, when="progress")
    got = run_many_ray(specs(), batch_size=3, progress=False, task_hook=hook, max_retries=2)
    assert (tmp_path / "crashed-1").exists()
    calls = Counter(line.split()[0] for line in (tmp_path / "calls.log").read_text().splitlines()
                    if line.split()[1] == "start")
    assert calls["1"] == 2 and all(v == 1 for k, v in calls.items() if k != "1")  # task 1 ran twice, others once
    for r in got:
        assert Counter(r.seeds) == Counter(int(s) for s in r.spec.seeds) and len(r.seeds) == len(set(r.seeds))
    assert_same(got, local_results)
    # a worker SIGKILLed mid-task (what the OOM killer does) is retried the same way
    (tmp_path / "sigkill").mkdir()
    hook = CrashOnce(str(tmp_path / "sigkill"), task_index=2, when="progress", mode="sigkill")
    assert_same(run_many_ray(specs(), batch_size=3, progress=False, task_hook=hook, max_retries=1), local_results)
    assert (tmp_path / "sigkill" / "crashed-2").exists()
    # an exception is retried too (retry_exceptions=True) ...
    hook = CrashOnce(str(tmp_path / "raise"), task_index=0, when="start", mode="raise")
    (tmp_path / "raise").mkdir()
    assert_same(run_many_ray(specs()[:1], batch_size=3, progress=False, task_hook=hook, max_retries=1),
                local_results[:1])
    # ... and without retries the failure names the run and its seeds
    (tmp_path / "noretry").mkdir()
    hook = CrashOnce(str(tmp_path / "noretry"), task_index=0, when="progress")
    with pytest.raises(RunError, match=r"task 0 \[run/field/M1 seeds 100000\.\.100002"):
        run_many_ray(specs()[:1], batch_size=3, progress=False, task_hook=hook, max_retries=0)


def test_robustness_command_on_ray(cluster, tmp_path):
    from evaluate.studies import robustness

    out = tmp_path / "rob"
    args = ["--out", str(out), "--backend", "ray", "--no-progress", "--field-seeds", "200000-200003",
            "--field-duration", "0.5", "--field-policies", "M1", "M4", "M4+residual", "--speeds", "0", "0.5",
            "--directions", "0", "180", "--param-errors", "0", "0.4", "--cell-episodes", "2", "--ex2-duration", "0.3"]
    assert robustness.main(args) == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["episodes"] == {"field": 12, "ex2": 8} and cfg["backend"]["backend"] == "ray"
    assert cfg["identical_episodes_field"]["all"] and cfg["git"] is not None and cfg["wall_time_s"] > 0
    for name in ("report.md", "tables/field.csv", "tables/ex2_grid.json", "episodes_field.csv",
                 "figures/field_rmse_distribution.png", "figures/ex2_heatmaps.png"):
        assert (out / name).is_file(), name
    grid = json.loads((out / "tables/ex2_grid.json").read_text())
    assert len(grid) == 4 and all(g["n_episodes"] == 2 for g in grid)
    assert robustness.main(args) == 2  # refuses an existing directory without --overwrite


def test_tiny_sweep_picks_a_best_trial(cluster, tmp_path):
    pytest.importorskip("stable_baselines3")
    from train import sweep

    out = tmp_path / "sweep"
    argv = ["--algo", "ppo", "--seeds", "0", "--grid", "learning_rate=3e-4,1e-3", "--steps", "800", "--out",
            str(out), "--select-episodes", "2", "--select-duration", "1", "--which", "final", "--verbose", "0", "--",
            "--n-envs", "4", "--train-duration", "1", "--eval-duration", "1", "--eval-freq", "400", "--n-eval", "2",
            "--checkpoint-freq", "0", "--verbose", "0", "--hp", 'net_arch={"pi": [16], "vf": [16]}',
            "--hp", "n_steps=50", "--hp", "batch_size=100", "--hp", "n_epochs=2"]
    assert sweep.main(argv) == 0
    summary = json.loads((out / "sweep.json").read_text())
    assert summary["status"] == "done" and len(summary["trials"]) == 2 and not summary["failed_trials"]
    best = summary["best_trial"]
    assert best[sweep.METRIC] == min(t[sweep.METRIC] for t in summary["trials"])
    assert (out / "best").resolve() == (out / "trials" / best["name"]).resolve()
    for t in summary["trials"]:
        d = out / "trials" / t["name"]
        for name in ("config.json", "model.zip", "eval_metrics.csv", "learning_curve.png", "trial.json",
                     "selection.json"):
            assert (d / name).is_file(), (t["name"], name)
        hp = json.loads((d / "config.json").read_text())["hyperparameters"]
        assert hp["learning_rate"] == t["param_learning_rate"]
        assert json.loads((d / "selection.json").read_text())["seeds"] == [100_000, 100_001]
    assert (out / "trials.csv").is_file() and (out / "learning_curves.png").is_file()


def test_benchmark_command_on_ray_equals_local(cluster, tmp_path):
    from evaluate import cli

    common = ["benchmark", "--policies", "M1", "M4", "--tasks", "suite-survey", "suite-station", "--seeds", "3", "4",
              "--set", "duration=0.5", "--no-progress", "--no-figures"]
    assert cli.main([*common, "--out", str(tmp_path / "local"), "--workers", "1"]) == 0
    assert cli.main([*common, "--out", str(tmp_path / "ray"), "--backend", "ray"]) == 0
    local, remote = (json.loads((tmp_path / d / "leaderboard.json").read_text()) for d in ("local", "ray"))
    assert remote["tasks"] == local["tasks"] and remote["leaderboard"] == local["leaderboard"]
    assert json.loads((tmp_path / "ray" / "config.json").read_text())["backend"] == "ray"
