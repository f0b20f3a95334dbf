"""``python -m evaluate benchmark``: a tiny run end to end with a user's reference, the score's rules, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from evaluate import cli
from evaluate.metrics.rl_stats import iqm, stratified_bootstrap_ci
from evaluate.studies.benchmark import benchmark_specs, episode_improvement, resolve_tasks
from rov_gym import get_scenario
from rov_gym.suite import BENCHMARK_TASKS, HELD_OUT_TASK

USER_REFERENCE = '''
import numpy as np


class Figure8:
    """A user's time-only reference: a small horizontal figure-eight."""

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        p, v, a = (np.zeros(t.shape + (6,)) for _ in range(3))
        w = 0.1
        p[..., 0], v[..., 0], a[..., 0] = 2 * np.sin(w * t), 2 * w * np.cos(w * t), -2 * w * w * np.sin(w * t)
        p[..., 1], v[..., 1], a[..., 1] = (np.sin(2 * w * t), 2 * w * np.cos(2 * w * t),
                                           -4 * w * w * np.sin(2 * w * t))
        return p, v, a
'''


def test_tiny_benchmark_with_a_user_reference_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    module = tmp_path / "my_refs.py"
    module.write_text(USER_REFERENCE)
    out = tmp_path / "bench"
    argv = ["benchmark", "--policies", "M1", "M4", "--tasks", "suite-survey", f"{module}:Figure8", "--seeds", "3",
            "4", "--set", "duration=1", "--out", str(out), "--workers", "1", "--no-progress"]
    assert cli.main(argv) == 0
    for name in ("leaderboard.md", "leaderboard.csv", "leaderboard.json", "benchmark.png", "config.json"):
        assert (out / name).is_file(), name
    board = json.loads((out / "leaderboard.json").read_text())
    user = board["tasks"][f"{module}:Figure8"]
    assert user["scenario"] == "field" and user["seeds"] == [3, 4]
    m1 = user["rows"]["M1"]
    assert m1["n"] == 2 and m1["diverged"] == 0 and m1["mean"]["pos_whole"] > 0
    assert board["tasks"]["suite-survey"]["rows"]["M4"]["score"]["value"] == 0.0  # the base scores 0
    assert sorted(r["policy"] for r in board["leaderboard"]) == ["M1", "M4"]
    config = json.loads((out / "config.json").read_text())
    assert config["tasks"][1]["overrides"]["trajectory"] == f"{module}:Figure8"
    assert config["scenario_overrides"] == {"duration": 1} and "versions" in config and "git" in config
    md = (out / "leaderboard.md").read_text()
    assert "| rank | policy |" in md and "## suite-survey" in md
    csv = (out / "leaderboard.csv").read_text().splitlines()
    assert csv[0].startswith("task,policy,held_out") and len(csv) == 1 + 2 * 2 + 2 * 2  # rows + aggregate rows


def test_default_tasks_are_the_families_with_the_held_out_one_on_their_test_seeds():
    tasks = resolve_tasks(None, None)
    assert [t.name for t in tasks] == list(BENCHMARK_TASKS)
    assert [t.name for t in tasks if t.held_out] == [HELD_OUT_TASK]
    for t in tasks:
        assert t.seeds == get_scenario(t.name).test_seeds
    replaced = resolve_tasks(["suite-station", "field"], [5, 6])
    assert all(t.seeds == (5, 6) for t in replaced)
    specs = benchmark_specs(replaced, ["M1"])  # M4 is added: every score pairs with it
    assert sorted({s.label for s in specs}) == ["M1", "M4"] and len(specs) == 4


def test_episode_improvement_rules():
    base = {"pos_ss": np.array([1.0, 1.0, np.nan, np.nan, 1.0]), "diverged": np.array([0, 0, 1, 1, 0], bool)}
    other = {"pos_ss": np.array([0.5, 4.0, 1.0, np.nan, np.nan]), "diverged": np.array([0, 0, 0, 1, 1], bool)}
    np.testing.assert_array_equal(episode_improvement(base, other), [0.5, -1.0, 1.0, 0.0, -1.0])


def test_vectorised_iqm_bootstrap_equals_the_generic_one():
    x = np.random.default_rng(3).normal(size=(40, 5))
    assert stratified_bootstrap_ci(x, iqm, reps=300) == stratified_bootstrap_ci(x, lambda m: iqm(m), reps=300)


@pytest.mark.parametrize(("argv", "match"), [
    (["--tasks", "suite-circle"], "unknown task 'suite-circle'"),
    (["--tasks", "suite-survey", "suite-survey"], "--tasks names a task twice"),
    (["--tasks", "no_such_module_xyz:Ref"], "cannot import reference module 'no_such_module_xyz'"),
    (["--set", "duration=-1"], "duration must be finite and > 0"),
    (["--policies", "M9"], "M9"),
])
def test_bad_input_is_one_named_line(tmp_path: Path, capsys: pytest.CaptureFixture, argv, match) -> None:
    status = cli.main(["benchmark", *argv, "--seeds", "0", "--set", "duration=0.2", "--out", str(tmp_path / "b"),
                       "--workers", "1", "--no-progress"] if "--set" not in argv else
                      ["benchmark", *argv, "--seeds", "0", "--out", str(tmp_path / "b"), "--workers", "1",
                       "--no-progress"])
    assert status == 2
    err = capsys.readouterr().err
    assert match in err and "Traceback" not in err
    assert not (tmp_path / "b").exists()
