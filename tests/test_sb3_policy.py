"""Saved SB3 models: the layouts users produce (a .zip with its statistics, rl_zoo3 run directories,
checkpoints), the statistics really applied, the space check, and what report.md and config.json say."""

from __future__ import annotations

import json
import pickle
import shutil
from collections import OrderedDict
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

sb3 = pytest.importorskip("stable_baselines3")
yaml = pytest.importorskip("yaml")

from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize  # noqa: E402

from agents.sb3_policy import SB3Policy, find_sb3_files, scenario_differences  # noqa: E402
from evaluate.cli import main as evaluate_main  # noqa: E402
from evaluate.engine.policies import resolve_policy  # noqa: E402
from rov_gym import ROVTrackEnv, get_scenario  # noqa: E402

ENV_ID = "ROVTrack-v0"
SHORT = {"scenario": "field", "duration": 0.2}


@pytest.fixture(scope="module")
def artefacts(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One untrained PPO model of ROVTrack-v0 and one set of VecNormalize statistics (non-trivial), saved once."""
    d = tmp_path_factory.mktemp("sb3")
    venv = VecNormalize(DummyVecEnv([lambda: ROVTrackEnv(**SHORT)]))
    venv.seed(0)
    venv.reset()
    rng = np.random.default_rng(0)
    for _ in range(40):
        venv.step(rng.uniform(-1, 1, (1, 6)).astype(np.float32))
    venv.save(d / "stats.pkl")
    model = sb3.PPO("MlpPolicy", ROVTrackEnv(**SHORT), n_steps=16, batch_size=16, device="cpu", seed=0)
    model.save(d / "model.zip")
    other = sb3.PPO("MlpPolicy", ROVTrackEnv(**SHORT), n_steps=16, batch_size=16, device="cpu", seed=1)
    other.save(d / "other.zip")  # different weights: tells best from final
    return {"model": d / "model.zip", "other": d / "other.zip", "stats": d / "stats.pkl"}


def _zoo_yaml(path: Path, data: dict) -> None:
    """As rl_zoo3 writes config.yml and args.yml: a YAML-dumped OrderedDict."""
    path.write_text(yaml.dump(OrderedDict(sorted(data.items()))))


def zoo_run(root: Path, a: dict[str, Path], *, env_kwargs: dict | None = None, stats: bool = True,
            config_extra: dict | None = None, best: bool = True) -> Path:
    """The directory rl_zoo3 2.x writes: <env>.zip, best_model.zip, <env>/{vecnormalize.pkl,config.yml,args.yml}."""
    run = root / "logs" / "ppo" / f"{ENV_ID}_1"
    params = run / ENV_ID
    params.mkdir(parents=True)
    shutil.copy(a["model"], run / f"{ENV_ID}.zip")
    if best:
        shutil.copy(a["other"], run / "best_model.zip")
    if stats:
        shutil.copy(a["stats"], params / "vecnormalize.pkl")
    kw = SHORT if env_kwargs is None else env_kwargs
    _zoo_yaml(params / "config.yml", {"normalize": True, "n_envs": 1, "policy": "MlpPolicy", "env_kwargs": kw,
                                       **(config_extra or {})})
    _zoo_yaml(params / "args.yml", {"algo": "ppo", "env": ENV_ID, "env_kwargs": kw, "eval_env_kwargs": None,
                                    "seed": 0})
    return run


def _weights(policy: SB3Policy) -> np.ndarray:
    return next(iter(policy.model.policy.parameters())).detach().numpy().copy()


def _saved_weights(path: Path) -> np.ndarray:
    return next(iter(sb3.PPO.load(path, device="cpu").policy.parameters())).detach().numpy()


# ---------------------------------------------------------------- layouts
def test_zip_with_statistics_beside_it(tmp_path: Path, artefacts: dict[str, Path]) -> None:
    for name in ("vecnormalize.pkl", "vec_normalize.pkl"):
        d = tmp_path / name.replace(".", "_")
        d.mkdir()
        shutil.copy(artefacts["model"], d / "agent.zip")
        shutil.copy(artefacts["stats"], d / name)
        f = find_sb3_files(d / "agent.zip")
        assert (f.model, f.statistics, f.layout, f.statistics_source) == (d / "agent.zip", d / name, "file", "found")
        pol = SB3Policy.load(d / "agent.zip", ROVTrackEnv(**SHORT))
        assert pol.obs_normalizer is not None and pol.get_params()["statistics_file"] == str(d / name)


def test_checkpoint_statistics_of_sb3_checkpoint_callback(tmp_path: Path, artefacts: dict[str, Path]) -> None:
    shutil.copy(artefacts["model"], tmp_path / "rl_model_2000_steps.zip")
    shutil.copy(artefacts["stats"], tmp_path / "rl_model_vecnormalize_2000_steps.pkl")
    shutil.copy(artefacts["stats"], tmp_path / "rl_model_vecnormalize_1000_steps.pkl")  # another checkpoint's
    f = find_sb3_files(tmp_path / "rl_model_2000_steps.zip")
    assert f.statistics == tmp_path / "rl_model_vecnormalize_2000_steps.pkl"


def test_zoo_run_directory_means_the_final_model_and_which_best_the_best(tmp_path: Path,
                                                                          artefacts: dict[str, Path]) -> None:
    run = zoo_run(tmp_path, artefacts)
    env = ROVTrackEnv(**SHORT)
    final = resolve_policy(str(run), env)
    assert final.kind == "sb3" and final.label == f"ppo/{ENV_ID}_1"  # logs/<algo>/<env_id>_<n>
    p = final.params
    assert (p["model_file"], p["layout"], p["which"]) == (str(run / f"{ENV_ID}.zip"), "rl_zoo3", "final")
    assert p["statistics_file"] == str(run / ENV_ID / "vecnormalize.pkl")
    assert np.array_equal(_weights(final.policy), _saved_weights(artefacts["model"]))
    best = resolve_policy(f"{run}:which=best", env)
    assert best.params["model_file"] == str(run / "best_model.zip") and best.label == f"ppo/{ENV_ID}_1[best]"
    assert best.params["statistics_file"] == str(run / ENV_ID / "vecnormalize.pkl")
    assert np.array_equal(_weights(best.policy), _saved_weights(artefacts["other"]))
    # the same through the dict form, and a model file of the run picks up the run's statistics
    assert resolve_policy({"name": str(run), "which": "best"}, env).params["model_file"] == str(run / "best_model.zip")
    inner = resolve_policy(str(run / "best_model.zip"), env)
    assert inner.params["statistics_file"] == str(run / ENV_ID / "vecnormalize.pkl")
    assert (p["warnings"], best.params["warnings"]) == ([], [])


def test_zoo_run_without_best_model_says_how_to_pick_the_other(tmp_path: Path, artefacts: dict[str, Path]) -> None:
    run = zoo_run(tmp_path, artefacts, best=False)
    with pytest.raises(ValueError, match=r"no best_model.zip.*which=final"):
        resolve_policy(f"{run}:which=best", ROVTrackEnv(**SHORT))
    with pytest.raises(ValueError, match=r"which must be one of \['final', 'best'\]"):
        resolve_policy(f"{run}:which=last", ROVTrackEnv(**SHORT))
    with pytest.raises(ValueError, match=r"unknown option\(s\) \['whic'\]"):
        resolve_policy(f"{run}:whic=best", ROVTrackEnv(**SHORT))


def test_plain_directory_keeps_the_existing_order(tmp_path: Path, artefacts: dict[str, Path]) -> None:
    shutil.copy(artefacts["other"], tmp_path / "best_model.zip")
    shutil.copy(artefacts["model"], tmp_path / "model.zip")
    assert find_sb3_files(tmp_path).model == tmp_path / "best_model.zip"
    assert find_sb3_files(tmp_path, which="final").model == tmp_path / "model.zip"
    assert find_sb3_files(tmp_path).layout == "directory"


def test_statistics_are_applied_to_what_the_model_sees(tmp_path: Path, artefacts: dict[str, Path]) -> None:
    run = zoo_run(tmp_path, artefacts)
    env = ROVTrackEnv(**SHORT)
    obs, _ = env.reset(seed=100000)
    with artefacts["stats"].open("rb") as f:
        stats = pickle.load(f)
    expected = np.clip((obs - stats.obs_rms.mean) / np.sqrt(stats.obs_rms.var + stats.epsilon),
                       -stats.clip_obs, stats.clip_obs)
    seen = []
    for spec in (str(run), f"{run}:stats=none"):
        pol = resolve_policy(spec, env).policy
        inner = pol.model.predict
        pol.model.predict = lambda o, _inner=inner, **kw: (seen.append(np.array(o)), _inner(o, **kw))[1]
        pol.predict(obs[None])
    np.testing.assert_allclose(seen[0][0], expected, rtol=1e-6)  # VecNormalize works in float32
    assert np.abs(seen[0][0] - obs).max() > 1.0  # the statistics change the observation materially
    np.testing.assert_array_equal(seen[1][0], obs)  # stats=none: raw


# ---------------------------------------------------------------- warnings and "none found"
def test_no_statistics_found_is_stated_and_warned_for_a_normalized_zoo_run(tmp_path: Path,
                                                                           artefacts: dict[str, Path]) -> None:
    run = zoo_run(tmp_path, artefacts, stats=False)
    p = resolve_policy(str(run), ROVTrackEnv(**SHORT)).params
    assert p["statistics_file"] is None and p["statistics"].startswith("none found (looked for")
    assert str(run / ENV_ID / "vecnormalize.pkl") in p["statistics"]
    assert any("normalize: True, but no statistics are applied" in w for w in p["warnings"])


def test_training_env_kwargs_that_differ_from_the_evaluated_scenario_warn(tmp_path: Path,
                                                                           artefacts: dict[str, Path]) -> None:
    run = zoo_run(tmp_path, artefacts, env_kwargs={"scenario": "field", "duration": 4.0, "tc": 7},
                  config_extra={"env_wrapper": [{"rov_gym.wrappers.SurvivalBonus": {"bonus": 5.0}},
                                                {"gymnasium.wrappers.TimeLimit": {"max_episode_steps": 100}}]})
    p = resolve_policy(str(run), ROVTrackEnv(**SHORT)).params
    text = " | ".join(p["warnings"])
    assert "duration: trained 4.0, evaluated 0.2" in text and "tc: trained 7.0, evaluated 5.0" in text
    assert "env_wrapper" in text and "TimeLimit" in text
    assert "SurvivalBonus" not in text  # changes only the reward: nothing to replay in an evaluation
    # numbers compare as numbers, and the default scenario of ROVTrack-v0 is the one the env uses
    assert scenario_differences({"scenario": "field", "duration": 0.2}, get_scenario("field", duration=0.2)) == []
    assert scenario_differences({}, get_scenario("paper-example-2")) == []
    assert "scenario" not in " ".join(scenario_differences({}, get_scenario("paper-example-2")))
    assert any(d.startswith("name: trained 'paper-example-2'") for d in scenario_differences({}, get_scenario("field")))


def test_report_and_config_name_model_and_statistics(tmp_path: Path, artefacts: dict[str, Path]) -> None:
    run = zoo_run(tmp_path, artefacts)
    bare = tmp_path / "bare"
    bare.mkdir()
    shutil.copy(artefacts["model"], bare / "agent.zip")
    out = tmp_path / "ev"
    rc = evaluate_main(["run", "--scenario", "field", "--set", "duration=0.2", "--policies", str(run),
                        str(bare / "agent.zip"), "--seeds", "100000", "--out", str(out), "--no-figures",
                        "--workers", "1", "--no-progress"])
    assert rc == 0
    report = (out / "report.md").read_text()
    runs = {r["policy"]["label"]: r["policy"]["params"] for r in json.loads((out / "config.json").read_text())["runs"]}
    stats = str(run / ENV_ID / "vecnormalize.pkl")
    assert runs[f"ppo/{ENV_ID}_1"]["statistics_file"] == stats
    assert runs[f"ppo/{ENV_ID}_1"]["model_file"] == str(run / f"{ENV_ID}.zip")
    assert runs["agent"]["statistics_file"] is None and runs["agent"]["statistics"].startswith("none found")
    assert f"`{run / f'{ENV_ID}.zip'}`" in report and f"statistics: `{stats}`" in report
    assert f"`{bare / 'agent.zip'}`" in report and "statistics: none found (looked for" in report


# ---------------------------------------------------------------- spaces
class _OtherSpaces(gym.Env):
    def __init__(self, obs_dim: int = 31, act_high: float = 1.0) -> None:
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float64)
        self.action_space = gym.spaces.Box(-act_high, act_high, (6,), np.float32)

    def reset(self, *, seed=None, options=None):  # noqa: ANN001, ANN201 - gymnasium's signature
        return np.zeros(self.observation_space.shape), {}

    def step(self, action):  # noqa: ANN001, ANN201
        return np.zeros(self.observation_space.shape), 0.0, False, False, {}


@pytest.mark.parametrize("env_kw, which", [({"obs_dim": 32}, "observation"), ({"act_high": 2.0}, "action")])
def test_space_mismatch_names_both_spaces(tmp_path: Path, env_kw: dict, which: str) -> None:
    model = sb3.PPO("MlpPolicy", _OtherSpaces(**env_kw), n_steps=16, batch_size=16, device="cpu")
    model.save(tmp_path / "m.zip")
    env = ROVTrackEnv(**SHORT)
    with pytest.raises(ValueError) as err:
        resolve_policy(str(tmp_path / "m.zip"), env)
    msg = str(err.value)
    assert f"{which} space" in msg and str(model.observation_space) in msg and str(model.action_space) in msg
    assert str(env.observation_space) in msg and str(env.action_space) in msg


def test_statistics_of_another_observation_shape_are_refused(tmp_path: Path, artefacts: dict[str, Path]) -> None:
    venv = VecNormalize(DummyVecEnv([lambda: _OtherSpaces(obs_dim=32)]))
    venv.save(tmp_path / "vecnormalize.pkl")
    shutil.copy(artefacts["model"], tmp_path / "agent.zip")
    with pytest.raises(ValueError, match=r"shape \(32,\).*\(31,\)"):
        resolve_policy(str(tmp_path / "agent.zip"), ROVTrackEnv(**SHORT))


def test_survival_bonus_changes_only_the_reward() -> None:
    from rov_gym.wrappers import SurvivalBonus, is_reward_only

    plain, wrapped = ROVTrackEnv(**SHORT), SurvivalBonus(ROVTrackEnv(**SHORT), bonus=2.5)
    o1, _ = plain.reset(seed=3)
    o2, _ = wrapped.reset(seed=3)
    np.testing.assert_array_equal(o1, o2)
    a = np.full(6, 0.3, dtype=np.float32)
    for _ in range(20):
        s1, s2 = plain.step(a), wrapped.step(a)
        np.testing.assert_array_equal(s1[0], s2[0])
        assert s2[1] == pytest.approx(s1[1] + 2.5) and s1[2:4] == s2[2:4]
    with pytest.raises(ValueError, match="bonus must be a finite number >= 0"):
        SurvivalBonus(ROVTrackEnv(**SHORT), bonus=-1)
    assert is_reward_only("rov_gym.wrappers.SurvivalBonus")
    assert not is_reward_only("gymnasium.wrappers.TimeLimit") and not is_reward_only("rov_gym.wrappers.is_reward_only")


def test_a_checkpoint_with_the_runs_final_statistics_is_warned(tmp_path: Path, artefacts: dict[str, Path]) -> None:
    import os

    run = zoo_run(tmp_path, artefacts)
    stats = run / ENV_ID / "vecnormalize.pkl"
    t = (run / "best_model.zip").stat().st_mtime
    os.utime(stats, (t + 60, t + 60))  # rl_zoo3 wrote the statistics again at the end of training
    env = ROVTrackEnv(**SHORT)
    best = resolve_policy(f"{run}:which=best", env).params["warnings"]
    assert any("best_model.zip runs with the final statistics" in w for w in best), best
    assert resolve_policy(str(run), env).params["warnings"] == []  # the final model: its own statistics


# ---------------------------------------------------------------- observation-function wrappers
def test_tracking_features_are_the_residual_learners_and_do_not_depend_on_where_the_path_is_or_the_time() -> None:
    from gymnasium.utils.env_checker import check_env

    from agents.residual_features import ResidualConfig, residual_features
    from rov_gym.features import TRACKING_FEATURE_DIM
    from rov_gym.wrappers import TrackingFeatures, replayed_observation

    env = TrackingFeatures(ROVTrackEnv(**SHORT), clip=8.0, pos_scale=0.03)
    check_env(env, skip_render_check=True)
    raw = ROVTrackEnv(**SHORT)
    o_raw, _ = raw.reset(seed=5)
    o_feat, _ = env.reset(seed=5)
    cfg = ResidualConfig(pos_scale=0.03, obs_clip=8.0)
    learner = residual_features(o_raw, np.zeros(6), np.zeros(6), cfg)[:TRACKING_FEATURE_DIM]
    np.testing.assert_array_equal(o_feat, learner)  # one implementation for both
    moved = o_raw.copy()
    moved[[0, 1, 2, 12, 13, 14]] += [40.0, -7.0, 3.0, 40.0, -7.0, 3.0]  # pose and reference shifted together
    moved[30] += 35.0  # later in the episode
    np.testing.assert_allclose(env.transform(moved[None])[0], o_feat, atol=1e-6)
    on_path = o_raw.copy()
    on_path[:3] = on_path[12:15]
    off_path = on_path.copy()
    off_path[0] += 0.01
    assert np.abs(env.transform(off_path[None]) - env.transform(on_path[None]))[0, :3].max() > 0.2  # 1 cm shows
    assert replayed_observation("rov_gym.wrappers.SurvivalBonus") is None
    assert replayed_observation("gymnasium.wrappers.TimeLimit", {"max_episode_steps": 3}) is None
    with pytest.raises(ValueError, match=r"unknown feature scale\(s\) \['pos'\]"):
        TrackingFeatures(ROVTrackEnv(**SHORT), pos=0.1)
    with pytest.raises(ValueError, match="clip must be a finite number > 0"):
        TrackingFeatures(ROVTrackEnv(**SHORT), clip=0)


def test_a_zoo_run_trained_behind_tracking_features_is_evaluated_behind_them(tmp_path: Path) -> None:
    from rov_gym.wrappers import TrackingFeatures

    wrapped = TrackingFeatures(ROVTrackEnv(**SHORT), clip=6.0)
    model = sb3.PPO("MlpPolicy", wrapped, n_steps=16, batch_size=16, device="cpu", seed=0)
    a = {"model": tmp_path / "m.zip", "other": tmp_path / "m.zip", "stats": tmp_path / "s.pkl"}
    model.save(a["model"])
    venv = VecNormalize(DummyVecEnv([lambda: TrackingFeatures(ROVTrackEnv(**SHORT), clip=6.0)]))
    venv.reset()
    for _ in range(30):
        venv.step(np.full((1, 6), 0.4, dtype=np.float32))
    venv.save(a["stats"])
    run = zoo_run(tmp_path, a, config_extra={"env_wrapper": [{"rov_gym.wrappers.SurvivalBonus": {"bonus": 5.0}},
                                                             {"rov_gym.wrappers.TrackingFeatures": {"clip": 6.0}}]})
    env = ROVTrackEnv(**SHORT)
    obs, _ = env.reset(seed=9)
    pol = resolve_policy(str(run), env).policy
    assert pol.get_params()["warnings"] == []  # replayed, so nothing to warn about
    stats = VecNormalize.load(str(a["stats"]), DummyVecEnv([lambda: wrapped]))
    expected, _ = model.predict(stats.normalize_obs(wrapped.transform(obs[None])), deterministic=True)
    np.testing.assert_array_equal(pol.predict(obs[None])[0], expected)
    # a wrapper the evaluation cannot apply before it: not replayed, and warned
    other = zoo_run(tmp_path / "b", a, config_extra={"env_wrapper": [
        {"gymnasium.wrappers.TimeLimit": {"max_episode_steps": 9}}, {"rov_gym.wrappers.TrackingFeatures": {}}]})
    with pytest.raises(ValueError, match="observation space"):
        resolve_policy(str(other), env)
    stacked = zoo_run(tmp_path / "c", a, config_extra={"env_wrapper": [
        {"rov_gym.wrappers.TrackingFeatures": {}}, {"rov_gym.wrappers.TrackingFeatures": {}}]})
    with pytest.raises(ValueError, match="stacks 2 observation wrappers"):
        resolve_policy(str(stacked), env)
