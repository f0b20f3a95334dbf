"""A hard kill loses no work: real ``python -m train`` / ``python -m evaluate`` subprocesses, ``SIGKILL``-ed at
named points (:mod:`train.faults`: during a step, inside an atomic file write, inside a checkpoint, during a
validation; the occurrence drawn from a seeded generator), then resumed.

After the last resume the run is complete at exactly the requested steps, every checkpoint and best model in
the directory loads (with the step count its name says), the learning curve has one row per scheduled evaluation
(none duplicated, none missing), SAC's replay buffer holds every transition of the run (it was restored from the
checkpoint), and no temporary file is left. While the run is unfinished, ``ResidualPolicy.load`` (what
``evaluate --policies DIR`` calls), ``train.ship`` and a new ``python -m train`` into it name it with the
command that resumes it. A killed ``evaluate`` leaves no results directory, and the next run names its stale
partial sibling. ``benchmarks/kill_resume.py`` runs the long variant (many kills at random times).
"""

from __future__ import annotations

import csv
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.residual import ResidualPolicy  # noqa: E402
from agents.residual_features import ResidualConfig  # noqa: E402
from agents.training_run import COMPLETE_MARKER, checkpoint_manifests, training_run_state  # noqa: E402
from train.algos import ALGORITHMS  # noqa: E402
from train.callbacks import read_eval_csv  # noqa: E402
from train.envs import make_train_env  # noqa: E402
from train.faults import start_pausing  # noqa: E402
from train.rundir import check_run_directory, plan_run  # noqa: E402
from train.ship import ship  # noqa: E402

EVAL_EVERY = 400
N_ENVS = 4
TINY = {
    "sac": ['net_arch={"pi": [16], "qf": [16]}', "learning_starts=100", "batch_size=64", "buffer_size=5000"],
    "ppo": ['net_arch={"pi": [16], "vf": [16]}', "n_steps=50", "batch_size=100", "n_epochs=2"],
}


def train_args(algo: str, out: Path, steps: int | None, *extra: str) -> list[str]:
    args = ["--algo", algo, "--out", str(out), "--n-envs", str(N_ENVS), "--train-duration", "1", "--eval-duration",
            "1", "--eval-freq", str(EVAL_EVERY), "--n-eval", "2", "--checkpoint-freq", "400", "--no-progress",
            "--verbose", "0", "--threads", "1", "--sim-threads", "1", *extra]
    if steps is not None:
        args += ["--steps", str(steps)]
    for hp in TINY[algo]:
        args += ["--hp", hp]
    return args


def spawn(module_args: list[str], log: Path, pause: str | None = None) -> tuple[subprocess.Popen, Path]:
    return start_pausing([sys.executable, "-m", *module_args], log, pause)


def kill(proc: subprocess.Popen) -> None:
    """SIGKILL the child's process group (the child and any worker it forked), then reap it."""
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL


def kill_at(module_args: list[str], log: Path, pause: str, timeout: float = 400.0) -> None:
    """Run the command until it pauses at ``pause`` (``point:k``), then SIGKILL it there."""
    proc, flag = spawn(module_args, log, pause)
    t0 = time.time()
    while not flag.exists():
        if proc.poll() is not None:
            pytest.fail(f"{module_args} ended (status {proc.returncode}) before pausing at {pause}:\n"
                        f"{log.read_text()[-3000:]}")
        if time.time() - t0 > timeout:
            kill(proc)
            pytest.fail(f"{module_args} did not reach {pause} in {timeout} s")
        time.sleep(0.05)
    kill(proc)


def run_to_end(module_args: list[str], log: Path) -> str:
    proc, _ = spawn(module_args, log)
    proc.wait(timeout=600)
    text = log.read_text()
    assert proc.returncode == 0, text[-3000:]
    return text


def assert_unfinished_and_named(out: Path, algo: str, capsys: pytest.CaptureFixture) -> None:
    """While killed: no COMPLETE.json, and every tool that loads the run names the command that resumes it."""
    state = training_run_state(out)
    assert state is not None and not state.complete
    resume = f"python -m train --out {out} --resume"
    with pytest.raises(ValueError, match="unfinished training run") as err, pytest.warns(RuntimeWarning):
        ResidualPolicy.load(out, env=None)
    assert resume in str(err.value)
    with pytest.raises(SystemExit, match="unfinished training run") as err:
        ship(out, dest=out.parent / "shipped")
    assert resume in str(err.value)
    with pytest.raises(FileExistsError, match="unfinished training run") as err:
        plan_run(out, resume=False, overwrite=False)
    assert resume in str(err.value)


def assert_complete(out: Path, algo: str, steps: int) -> dict:
    """The run finished at exactly ``steps``; everything in it loads; one learning-curve row per evaluation."""
    cfg = json.loads((out / "config.json").read_text())
    assert json.loads((out / COMPLETE_MARKER).read_text())["num_timesteps"] == cfg["num_timesteps"] == steps
    assert check_run_directory(out) == []  # every model loads with its steps, one row per evaluation, no temp file
    assert len(list((out / "checkpoints").glob("model_*_steps.zip"))) == steps // 400
    rows = [int(float(r["timesteps"])) for r in read_eval_csv(out / "eval_metrics.csv")]
    assert rows == list(range(0, steps + 1, EVAL_EVERY))
    best = max(read_eval_csv(out / "eval_metrics.csv"), key=lambda r: float(r["mean_reward"]))
    assert json.loads((out / "policy_best.json").read_text())["steps_of_best"] == int(float(best["timesteps"]))
    logged = []
    for seg in cfg["segments"]:  # SB3's progress.csv of each segment, cut back to the checkpoint it resumed from
        with (out / seg["log"] / "progress.csv").open() as f:
            logged += [int(float(r["time/total_timesteps"])) for r in csv.DictReader(f) if r["time/total_timesteps"]]
    assert logged == sorted(logged) and logged[-1] == steps
    assert not list(out.parent.glob(f".{out.name}.*"))
    return cfg


def test_ppo_killed_in_a_checkpoint_and_in_a_validation_resumes_to_the_requested_steps(tmp_path, capsys):
    out, steps = tmp_path / "ppo", 2000
    # killed inside its second checkpoint (step 800): model file written, manifest not
    kill_at(["train", *train_args("ppo", out, steps)], tmp_path / "1.log", "checkpoint:2")
    assert (out / "checkpoints" / "model_800_steps.zip").exists()
    assert not (out / "checkpoints" / "checkpoint_800_steps.json").exists()
    assert_unfinished_and_named(out, "ppo", capsys)
    # resumed from step 400, killed in its second validation (step 1200: the row is not written)
    kill_at(["train", *train_args("ppo", out, None, "--resume")], tmp_path / "2.log", "eval:2")
    assert [int(float(r["timesteps"])) for r in read_eval_csv(out / "eval_metrics.csv")] == [0, 400, 800]
    text = run_to_end(["train", *train_args("ppo", out, None, "--resume")], tmp_path / "3.log")
    assert "resuming ppo from" in text and "at 800 steps" in text
    cfg = assert_complete(out, "ppo", steps)
    assert [s.get("killed", False) for s in cfg["segments"]] == [True, True, False]
    assert [s.get("resumed_from_timesteps") for s in cfg["segments"][:2]] == [400, 800]


def test_sac_killed_in_a_step_and_in_a_file_write_keeps_its_replay_buffer(tmp_path, capsys):
    rng = random.Random(20)
    out, steps = tmp_path / "sac", 1600
    k_step, k_write = rng.randint(150, 300), rng.randint(1, 6)
    kill_at(["train", *train_args("sac", out, steps)], tmp_path / "1.log", f"step:{k_step}")
    assert_unfinished_and_named(out, "sac", capsys)
    kill_at(["train", *train_args("sac", out, None, "--resume")], tmp_path / "2.log", f"write:{k_write}")
    run_to_end(["train", *train_args("sac", out, None, "--resume")], tmp_path / "3.log")
    cfg = assert_complete(out, "sac", steps)
    assert cfg["segments"][0]["resumed_from_timesteps"] >= 400  # (step:{k_step} is past the first checkpoint)
    model = ALGORITHMS["sac"].load(out / "model.zip", device="cpu")
    model.load_replay_buffer(out / "replay_buffer.pkl")
    assert model.replay_buffer.size() * N_ENVS == steps  # every transition of the run, across the kills
    newest = json.loads(checkpoint_manifests(out)[-1][1].read_text())
    assert [p.name for p in (out / "checkpoints").glob("*replay_buffer*")] == [newest["replay_buffer"]]


def test_killed_evaluate_leaves_no_results_and_the_next_run_names_its_partial(tmp_path, capsys):
    from evaluate.__main__ import main as evaluate_main

    out = tmp_path / "res"
    args = ["run", "--scenario", "field", "--policies", "M4", "--seeds", "100000-100001", "--set", "duration=1",
            "--out", str(out), "--no-progress", "--workers", "1"]
    proc, _ = spawn(["evaluate", *args], tmp_path / "eval.log")
    t0 = time.time()
    while not list(tmp_path.glob(".res.partial-*")):  # killed while it writes its outputs
        assert proc.poll() is None, (tmp_path / "eval.log").read_text()[-3000:]
        assert time.time() - t0 < 300
        time.sleep(0.01)
    kill(proc)
    (partial,) = tmp_path.glob(".res.partial-*")
    assert not out.exists()
    assert evaluate_main([*args, "--no-figures"]) == 0
    err = capsys.readouterr().err
    assert f"note: {partial} holds the partial results" in err and f"rm -r {partial}" in err
    assert (out / "report.md").exists()


def test_training_seed_schedule_continues_after_resume():
    a = make_train_env(3, ResidualConfig(), train_duration=0.2, seed=7).venv
    a.reset()
    zero = np.zeros((3, a.action_space.shape[0]), dtype=np.float32)
    for _ in range(7):  # 0.2 s episodes of 4 RL steps: every env has ended one episode
        a.step(zero)
    state = a.schedule_state()
    assert state["drawn"] > 3
    b = make_train_env(3, ResidualConfig(), train_duration=0.2, seed=7).venv
    b.resume_schedule(json.loads(json.dumps(state)))
    b.reset()
    assert b.schedule_state() == state  # the same episodes restart, the same seeds come next
    assert [b._seed_list.next() for _ in range(5)] == [a._seed_list.next() for _ in range(5)]


def test_stale_partial_training_directory_is_named_with_resume_and_remove_commands(tmp_path, cli_error):
    out = tmp_path / "x"
    partial = tmp_path / ".x.partial-999999999-abcdef"  # a pid no process has
    (partial / "checkpoints").mkdir(parents=True)
    (partial / "config.json").write_text(json.dumps({"residual": {}, "steps": 10, "num_timesteps": 0,
                                                     "segments": [{"running": True}]}))
    with pytest.raises(FileExistsError) as err:
        plan_run(out, resume=False, overwrite=False)
    assert f"mv {partial} {out} && python -m train --out {out} --resume" in str(err.value)
    assert f"rm -r {partial}" in str(err.value)
    with pytest.raises(ValueError, match="config.json not found") as err:
        plan_run(out, resume=True, overwrite=False)
    assert str(partial) in str(err.value)
    from evaluate.cli import main as evaluate_main  # evaluate --policies DIR names it too

    status, line = cli_error(evaluate_main, ["run", "--policies", str(out), "--out", str(tmp_path / "res")])
    assert status == 2 and "the work of a killed training run is in" in line and f"rm -r {partial}" in line


def test_overwrite_builds_beside_the_old_run_and_names_an_unfinished_replacement(tmp_path):
    out = tmp_path / "x"
    out.mkdir()
    (out / "config.json").write_text(json.dumps({"residual": {}, "steps": 10, "num_timesteps": 10,
                                                 "run_format": 2}))
    (out / COMPLETE_MARKER).write_text("{}")
    target = plan_run(out, resume=False, overwrite=True)
    assert target.work == tmp_path / "x.next" and target.out == out
    target.work.mkdir()
    (target.work / "config.json").write_text(json.dumps({"residual": {}, "steps": 10, "run_format": 2}))
    # killed before it completed: the old run is intact, the replacement is named, --resume continues it
    assert (out / COMPLETE_MARKER).exists()
    with pytest.raises(FileExistsError, match=f"unfinished run replacing {out} is in {target.work}"):
        plan_run(out, resume=False, overwrite=True)
    assert plan_run(out, resume=True, overwrite=False).work == target.work
    (target.work / COMPLETE_MARKER).write_text("{}")
    target.commit()
    assert json.loads((out / "config.json").read_text()).get("num_timesteps") is None and not target.work.exists()


def test_sweep_summary_never_counts_a_killed_trial_as_finished(tmp_path):
    from types import SimpleNamespace

    from train import sweep

    def trial(seed: int, complete: bool | None) -> dict:
        d = tmp_path / "trials" / sweep.trial_name(seed, {})
        if complete is not None:
            d.mkdir(parents=True)
            (d / "config.json").write_text(json.dumps({"residual": {}, "steps": 10, "run_format": 2}))
            if complete:
                (d / COMPLETE_MARKER).write_text("{}")
        return {sweep.METRIC: 1.0 + seed, "select_pos_rmse_ss": 1.0, "select_diverged": 0, "num_timesteps": 10,
                "train_wall_time_s": 1.0, "which": "final", "trial_dir": str(d)}

    results = [SimpleNamespace(config={"seed": 0, "params": {}}, metrics=trial(0, True), error=None),
               SimpleNamespace(config={"seed": 1, "params": {}}, metrics=trial(1, False), error=None),  # killed run
               SimpleNamespace(config={"seed": 2, "params": {}}, metrics={}, error=None),  # never started
               SimpleNamespace(config={"seed": 3, "params": {}}, metrics={}, error=RuntimeError("boom"))]
    rows, failed, unfinished = sweep._collect_trials(results, tmp_path)
    assert [r["seed"] for r in rows] == [0] and [f["name"] for f in failed] == ["seed3"]
    assert [u["name"] for u in unfinished] == ["seed1", "seed2"]
    assert "python -m train --out" in unfinished[0]["training"] and unfinished[1]["training"] == "not started"
    assert sweep._status(rows, failed, unfinished) == "incomplete"


def test_a_run_being_written_is_locked_against_a_second_writer(tmp_path):
    from agents.training_run import training_run_state
    from train.rundir import run_lock

    run = tmp_path / "x"
    with run_lock(run):
        (run / "config.json").write_text(json.dumps({"residual": {}, "steps": 10, "run_format": 2}))
        assert "still being written by a live process" in training_run_state(run).message()
        with pytest.raises(FileExistsError, match="being written by another live process"), run_lock(run):
            pass
    assert "resume it with: python -m train --out" in training_run_state(run).message()
