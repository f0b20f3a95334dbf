"""RL Baselines3 Zoo end to end: train a few thousand steps through ``rl_zoo3.train`` with the shipped
``ppo.yml`` (``train.zoo.config_file("ppo")``) on a 1 s ``field`` episode, then score the run directory with
``python -m evaluate``: the run's statistics must be found, named and applied. Also the note on ``TimeLimit``
(docs/learned.md)."""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rl_zoo3")
sb3 = pytest.importorskip("stable_baselines3")

from evaluate.engine.policies import resolve_policy  # noqa: E402
from rov_gym import ENV_ID, ROVTrackEnv  # noqa: E402
from train.zoo import config_file  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DURATION = 1.0


def _run(args: list[str], cwd: Path, timeout: float) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{args[:2]} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


@pytest.fixture(scope="module")
def zoo_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``python -m rl_zoo3.train`` as docs/learned.md gives it, shortened (-n 2048, 1 s episodes)."""
    logs = tmp_path_factory.mktemp("zoo") / "logs"
    _run(["-m", "rl_zoo3.train", "--algo", "ppo", "--env", ENV_ID, "--gym-packages", "rov_gym",
          "--conf-file", str(config_file("ppo")),
          "--env-kwargs", "scenario:'field'", f"duration:{DURATION}", "-n", "2048", "--eval-freq", "1024",
          "--eval-episodes", "2", "--seed", "0", "--num-threads", "1", "-f", str(logs)], logs.parent, timeout=150)
    run = logs / "ppo" / f"{ENV_ID}_1"
    assert (run / f"{ENV_ID}.zip").is_file() and (run / ENV_ID / "vecnormalize.pkl").is_file()
    return run


def test_evaluate_scores_a_zoo_run_with_its_statistics(zoo_run: Path) -> None:
    out = zoo_run.parent / "ev"
    proc = _run(["-m", "evaluate", "run", "--scenario", "field", "--set", f"duration={DURATION}", "--policies",
                 str(zoo_run), "--seeds", "100000-100001", "--out", str(out), "--no-figures", "--workers", "1",
                 "--no-progress"], zoo_run.parent, timeout=150)
    stats = zoo_run / ENV_ID / "vecnormalize.pkl"
    (run,) = json.loads((out / "config.json").read_text())["runs"]
    p = run["policy"]["params"]
    assert (p["model_file"], p["statistics_file"], p["layout"]) == (str(zoo_run / f"{ENV_ID}.zip"), str(stats),
                                                                    "rl_zoo3")
    assert p["warnings"] == [] and "warning" not in proc.stderr  # trained and evaluated on the same scenario
    report = (out / "report.md").read_text()
    assert f"model `{zoo_run / f'{ENV_ID}.zip'}`" in report and f"statistics: `{stats}`" in report


def test_the_zoo_statistics_change_what_the_model_sees(zoo_run: Path) -> None:
    from rov_gym.wrappers import TrackingFeatures

    env = ROVTrackEnv("field", duration=DURATION)
    obs, _ = env.reset(seed=100000)
    with (zoo_run / ENV_ID / "vecnormalize.pkl").open("rb") as f:
        stats = pickle.load(f)
    features = TrackingFeatures(ROVTrackEnv("field", duration=DURATION)).transform(obs[None])[0]  # ppo.yml's wrapper
    expected = np.clip((features - stats.obs_rms.mean) / np.sqrt(stats.obs_rms.var + stats.epsilon),
                       -stats.clip_obs, stats.clip_obs)
    pol = resolve_policy(str(zoo_run), env).policy
    seen = []
    inner = pol.model.predict
    pol.model.predict = lambda o, **kw: (seen.append(np.array(o)), inner(o, **kw))[1]
    action, _ = pol.predict(obs[None])
    np.testing.assert_allclose(seen[0][0], expected, rtol=1e-5, atol=1e-6)
    assert np.abs(seen[0][0] - features).max() > 1.0
    raw, _ = resolve_policy(f"{zoo_run}:stats=none", env).predict(obs[None])
    assert not np.allclose(action, raw)  # the statistics change the action too


def test_timelimit_outside_monitor_never_ends_an_episode_for_sb3() -> None:
    """The note of docs/learned.md: rl_zoo3 builds envs with ``make_vec_env(wrapper_class=env_wrapper)``, which puts the
    wrapper outside SB3's ``Monitor``; a ``TimeLimit`` there resets the env before ``Monitor`` sees an episode
    end, so no ``info["episode"]`` ever appears and ``evaluate_policy`` (which counts those) never returns.
    The ``duration`` env kwarg ends episodes inside the env, where ``Monitor`` sees them."""
    from gymnasium.wrappers import TimeLimit
    from stable_baselines3.common.env_util import make_vec_env

    def episodes(**kw: object) -> int:
        venv = make_vec_env(ENV_ID, n_envs=1, seed=0, **kw)
        venv.reset()
        n = 0
        for _ in range(60):
            _, _, dones, infos = venv.step(np.zeros((1, 6), dtype=np.float32))
            n += sum("episode" in info for info in infos)
        return n

    assert episodes(env_kwargs={"scenario": "field"}, wrapper_class=TimeLimit,
                    wrapper_kwargs={"max_episode_steps": 20}) == 0
    assert episodes(env_kwargs={"scenario": "field", "duration": 0.2}) == 3
