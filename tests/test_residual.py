"""Residual RL environment and the ``M4 + residual`` drop-in policy."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents import make_policy  # noqa: E402
from agents.residual import NumpyActor, ResidualPolicy  # noqa: E402
from agents.residual_features import (  # noqa: E402
    BASE_STATE_NAMES,
    FEATURE_DIM,
    FEATURE_NAMES,
    ResidualConfig,
    base_state_features,
    combine_actions,
    residual_features,
)
from rov_gym.scenarios import get_scenario  # noqa: E402
from rov_gym.vector_env import ROVTrackVectorEnv  # noqa: E402
from train.residual_env import ResidualEnv, ResidualVecEnv  # noqa: E402

SHORT = {"duration": 1.0}  # 100 control steps of the field scenario
SEEDS = list(get_scenario("field").eval_seeds[:3])


def m4(env):
    return make_policy("M4", env)


def random_actor(seed: int = 0, scale: float = 0.3) -> NumpyActor:
    rng = np.random.default_rng(seed)
    return NumpyActor([(rng.normal(0, scale, (16, FEATURE_DIM)), rng.normal(0, 0.1, 16)),
                       (rng.normal(0, scale, (6, 16)), rng.normal(0, 0.1, 6))], "relu", "tanh")


def test_feature_layout_and_body_frame():
    assert len(FEATURE_NAMES) == FEATURE_DIM == 39
    obs = np.zeros(31)
    obs[0] = 0.05  # 5 cm north of the reference
    obs[5] = np.pi / 2  # heading east: north is to port, i.e. body -y
    f = residual_features(obs, np.zeros(6), np.zeros(6), ResidualConfig())
    assert f.dtype == np.float32 and f.shape == (39,)
    assert f[0] == pytest.approx(0.0, abs=1e-6)
    assert f[1] == pytest.approx(-np.log(2.0), rel=1e-5)  # symlog at one scale (0.05 m)
    assert np.allclose(f[24:27], [0, 0, 1])  # gravity along body z when level
    big = obs.copy()
    big[2] = 1e9
    assert np.all(np.abs(residual_features(big, np.zeros(6), np.zeros(6))) <= 10)


def test_combine_zero_residual_is_exact():
    base = np.random.default_rng(1).uniform(-1, 1, (5, 6)).astype(np.float32)
    out = combine_actions(base, np.zeros((5, 6)), np.full(6, 0.3))
    assert out.dtype == np.float32 and np.array_equal(out, base)


def test_config_validation_and_round_trip():
    cfg = ResidualConfig(authority=(0.1, 0.2, 0.3, 0.1, 0.1, 0.1), hold=3)
    assert ResidualConfig.from_dict(cfg.as_dict()) == cfg
    with pytest.raises(ValueError, match="authority"):
        ResidualConfig(authority=0.0)
    with pytest.raises(ValueError, match="hold"):
        ResidualConfig(hold=0)
    with pytest.raises(ValueError, match="unknown"):
        ResidualConfig.from_dict({"nope": 1})


def test_residual_gate_fades_the_wrench_residual_with_the_position_error():
    """``residual_gate`` g: full authority for |e_p| <= g, linear to none at 2 g, none beyond; the zero residual and
    the base command untouched; bad gates named."""
    from agents.residual_features import ResidualStepper, ZeroPolicy

    gate = 0.1
    stepper = ResidualStepper(ZeroPolicy(), ResidualConfig(authority=0.5, residual_gate=gate))
    errors = np.array([0.0, 0.05, 0.1, 0.15, 0.2, 3.0])
    obs = np.zeros((errors.size, 31))
    obs[:, 0] = errors * 0.6  # |e_p| = errors, split over x and z
    obs[:, 2] = errors * 0.8
    stepper.observe(obs, np.ones(errors.size, dtype=bool))
    stepper.hold(np.ones((errors.size, 6)))
    expected = 0.5 * np.array([1.0, 1.0, 1.0, 0.5, 0.0, 0.0])
    assert np.allclose(stepper.act(), expected[:, None] * np.ones(6), atol=1e-7)
    ungated = ResidualStepper(ZeroPolicy(), ResidualConfig(authority=0.5))
    ungated.observe(obs, np.ones(errors.size, dtype=bool))
    ungated.hold(np.ones((errors.size, 6)))
    assert np.allclose(ungated.act(), 0.5)
    for bad in (-0.1, np.inf, np.nan):
        with pytest.raises(ValueError, match="residual_gate"):
            ResidualConfig(residual_gate=bad)
    # gate_attitude=False: X, Y, Z fade as above, K, M, N keep their full authority at every error
    translation_only = ResidualStepper(ZeroPolicy(), ResidualConfig(authority=0.5, residual_gate=gate,
                                                                    gate_attitude=False))
    translation_only.observe(obs, np.ones(errors.size, dtype=bool))
    translation_only.hold(np.ones((errors.size, 6)))
    act = translation_only.act()
    assert np.allclose(act[:, :3], expected[:, None], atol=1e-7)
    assert np.allclose(act[:, 3:], 0.5, atol=1e-7)
    assert ResidualConfig.from_dict({"residual_gate": gate}).gate_attitude  # saved configs without the key


def test_sb3_and_gymnasium_check_env():
    from gymnasium.utils.env_checker import check_env as gym_check_env
    from stable_baselines3.common.env_checker import check_env

    env = ResidualEnv(base=m4, scenario="field", **SHORT)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # SB3's checker warns about any deviation
        check_env(env)
    gym_check_env(ResidualEnv(base=m4, scenario="field", **SHORT), skip_render_check=True)


def test_zero_residual_policy_reproduces_m4_exactly():
    n = len(SEEDS)
    env_a = ROVTrackVectorEnv(n, scenario="field", autoreset_mode="disabled", **SHORT)
    env_b = ROVTrackVectorEnv(n, scenario="field", autoreset_mode="disabled", **SHORT)
    base, policy = m4(env_a), ResidualPolicy.zero(env_b)
    obs_a, _ = env_a.reset(seed=SEEDS)
    obs_b, _ = env_b.reset(seed=SEEDS)
    start = np.ones(n, dtype=bool)
    for _ in range(env_a.n_steps):
        a, _ = base.predict(obs_a, episode_start=start)
        b, _ = policy.predict(obs_b, episode_start=start)
        assert b.dtype == a.dtype and np.array_equal(a, b)
        start = np.zeros(n, dtype=bool)
        obs_a, *_ = env_a.step(a)
        obs_b, *_ = env_b.step(b)
    # single observations, episode start inferred from t = 0
    single = ResidualPolicy.zero(env_a)
    base1 = m4(env_a)
    obs, _ = env_a.reset(seed=SEEDS)
    for _ in range(20):
        a, _ = base1.predict(obs[0], episode_start=np.array([_ == 0]))
        b, _ = single.predict(obs[0])
        assert np.array_equal(a, b)
        obs, *_ = env_a.step(np.tile(a, (n, 1)))


def _m4_reference_episode() -> tuple[ROVTrackVectorEnv, np.ndarray, list[tuple[np.ndarray, dict]]]:
    """M4 alone on the native env, ``SEEDS``, one ``SHORT`` episode: the env, the final observation and every
    step's ``(reward, info)``."""
    ref = ROVTrackVectorEnv(len(SEEDS), scenario="field", autoreset_mode="disabled", **SHORT)
    base = m4(ref)
    obs, _ = ref.reset(seed=SEEDS)
    start = np.ones(len(SEEDS), dtype=bool)
    steps = []
    for _ in range(ref.n_steps):
        a, _ = base.predict(obs, episode_start=start)
        start[:] = False
        obs, r, _, _, info = ref.step(a)
        steps.append((r, info))
    return ref, obs, steps


def test_zero_residual_env_runs_m4():
    """The residual env with r = 0 runs exactly M4's episode (single and vector)."""
    n = len(SEEDS)
    ref, final, steps = _m4_reference_episode()
    rewards = np.sum([r for r, _ in steps], axis=0)
    venv = ResidualVecEnv(n, base=m4, seeds=SEEDS, scenario="field", **SHORT)
    venv.reset()
    total = np.zeros(n)
    hold = venv.config.hold
    for _ in range(ref.n_steps // hold):
        _, r, done, infos = venv.step(np.zeros((n, 6), dtype=np.float32))
        total += r
    assert done.all()
    assert np.allclose(total, rewards, rtol=1e-5)  # float32 rewards
    assert np.array_equal(np.stack([i["terminal_observation"][:6] for i in infos]),
                          residual_features(final, np.zeros((n, 6)), np.zeros((n, 6)))[:, :6])
    for info, s in zip(infos, SEEDS, strict=True):
        assert info["TimeLimit.truncated"] and info["episode_seed"] == s
        assert info["episode_metrics"]["steps"] == ref.n_steps
    env = ResidualEnv(base=m4, scenario="field", **SHORT)
    env.reset(seed=SEEDS[0])
    tot, done = 0.0, False
    while not done:
        _, r, term, trunc, info = env.step(np.zeros(6, dtype=np.float32))
        tot += r
        done = term or trunc
    assert tot == pytest.approx(rewards[0], rel=1e-9)
    assert info["episode_metrics"]["steps"] == ref.n_steps


def test_excess_weight_prices_the_undelivered_request_and_the_metrics_carry_both_efforts():
    """``RewardShaping.excess_weight`` charges ``||tau_request - tau_applied||^2`` per control step, and the episode
    metrics hold both ``∫||tau_applied||^2`` (``effort``) and ``∫||tau_request||^2`` (``effort_request``), as the
    native env records them over M4's saturated approach."""
    n = len(SEEDS)
    ref, _, steps = _m4_reference_episode()
    excess = sum(np.sum((info["tau_request"] - info["tau_applied"]) ** 2, axis=1) for _, info in steps)
    request = sum(np.sum(info["tau_request"] ** 2, axis=1) * ref.dt for _, info in steps)
    applied = sum(np.sum(info["tau_applied"] ** 2, axis=1) * ref.dt for _, info in steps)
    assert np.all(excess > 1e5) and np.all(request > 1.3 * applied)  # M4 saturates in the approach
    venv = ResidualVecEnv(n, base=m4, seeds=SEEDS, scenario="field",
                          reward={"env_weight": 0.0, "excess_weight": 1e-3}, **SHORT)
    venv.reset()
    total = np.zeros(n)
    for _ in range(ref.n_steps // venv.config.hold):
        _, r, done, infos = venv.step(np.zeros((n, 6), dtype=np.float32))
        total += r
    assert done.all()
    np.testing.assert_allclose(total, -1e-3 * excess, rtol=1e-5)  # float32 rewards
    np.testing.assert_allclose([i["episode_metrics"]["effort_request"] for i in infos], request, rtol=1e-9)
    np.testing.assert_allclose([i["episode_metrics"]["effort"] for i in infos], applied, rtol=1e-9)


def test_rate_weight_prices_the_change_of_the_held_residual_once_per_rl_step():
    """``RewardShaping.rate_weight`` charges ``rate_weight * hold * ||r_t - r_{t-1}||^2`` per RL step, from a zero
    residual at the episode's start, and nothing while the residual is held (the only term here)."""
    venv = ResidualVecEnv(2, base=m4, seeds=[5, 6], scenario="field",
                          reward={"env_weight": 0.0, "rate_weight": 0.01}, **SHORT)
    hold = venv.config.hold
    venv.reset()
    a = np.array([[0.5, -0.5, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]], dtype=np.float32)
    _, r0, _, _ = venv.step(a)
    _, r1, _, _ = venv.step(a)
    _, r2, _, _ = venv.step(-a)
    scale = venv.batch.reward.reward_scale
    np.testing.assert_allclose(r0, -scale * 0.01 * hold * np.sum(a.astype(float) ** 2, axis=1), rtol=1e-6)
    assert np.all(r1 == 0.0)
    np.testing.assert_allclose(r2, -scale * 0.01 * hold * np.sum((2 * a.astype(float)) ** 2, axis=1), rtol=1e-6)


def test_residual_flip_rate_counts_the_sign_changes_of_the_held_residual():
    """An action that flips sign every RL step on X and Y and holds on Z (authority on X, Y, Z) ends its
    episode with ``residual_flip_rate`` = (flips on X and Y) / (RL steps x 3 DOFs)."""
    venv = ResidualVecEnv(1, base=m4, config={"authority": (1.5, 1.5, 1.5, 0, 0, 0)}, seeds=[5], scenario="field",
                          **SHORT)
    n_rl = int(round(SHORT["duration"] / venv.batch.venv.dt)) // venv.config.hold
    venv.reset()
    for k in range(n_rl):
        sign = 1.0 if k % 2 == 0 else -1.0
        _, _, done, infos = venv.step(np.array([[0.3 * sign, -0.2 * sign, 0.1]], dtype=np.float32))
    assert done.all()
    assert infos[0]["episode_metrics"]["residual_flip_rate"] == pytest.approx(2 * (n_rl - 1) / (3 * n_rl))


def test_vector_env_seed_list_restarts_and_autoresets():
    venv = ResidualVecEnv(2, base=m4, seeds=[5, 6, 7, 8], scenario="field", duration=0.1)  # 10 steps = 2 RL steps
    o1 = venv.reset()
    assert venv.episode_seeds == [5, 6]
    for _ in range(2):
        o, r, d, infos = venv.step(np.zeros((2, 6), dtype=np.float32))
    assert d.all() and venv.episode_seeds == [7, 8]
    assert np.all(o[:, 33:39] == 0)  # previous residual reset
    o2 = venv.reset()
    assert venv.episode_seeds == [5, 6] and np.array_equal(o1, o2)


def test_residual_policy_matches_residual_env():
    """The drop-in policy on raw observations follows the training env step for step (nonzero residual)."""
    n = len(SEEDS)
    actor = random_actor()
    cfg = ResidualConfig(authority=0.3, hold=5)
    venv = ResidualVecEnv(n, base=m4, config=cfg, seeds=SEEDS, scenario="field", **SHORT)
    feats = venv.reset()
    raw_env = ROVTrackVectorEnv(n, scenario="field", autoreset_mode="disabled", **SHORT)
    policy = ResidualPolicy(m4(raw_env), actor, cfg)
    obs, _ = raw_env.reset(seed=SEEDS)
    start = np.ones(n, dtype=bool)
    for _ in range(raw_env.n_steps // cfg.hold - 1):
        feats, *_ = venv.step(actor(feats).astype(np.float32))
        for _k in range(cfg.hold):
            a, _ = policy.predict(obs, episode_start=start)
            start[:] = False
            obs, *_ = raw_env.step(a)
        assert np.array_equal(obs, venv.raw_observations)


def test_residual_policy_from_env_wrappers():
    env = ResidualEnv(base=m4, scenario="field", **SHORT)
    assert env.dt == pytest.approx(0.01)
    policy = ResidualPolicy.zero(env)
    assert policy.dt == pytest.approx(0.01)


BLOCKER = """
import sys
BLOCKED = ("torch", "stable_baselines3", "train")

class Blocker:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"blocked import of {name}")
        return None

sys.meta_path.insert(0, Blocker())
"""


def run_blocked(code: str) -> str:
    """Run ``code`` in a fresh interpreter where importing torch, stable_baselines3 or train raises."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    proc = subprocess.run([sys.executable, "-c", BLOCKER + code], capture_output=True, text=True, cwd=root,
                          env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"}, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_shipped_policies_run_without_torch_sb3_or_train():
    """M4+residual, PPO and SAC (and every shipped training seed) load and predict with NumPy only."""
    out = run_blocked("""
import numpy as np
from agents.residual import PRETRAINED_DIR, SHIPPED, ResidualPolicy, shipped_path
from rov_gym.vector_env import ROVTrackVectorEnv
env = ROVTrackVectorEnv(2, scenario="field", duration=0.2)
paths = [shipped_path(name) for name in SHIPPED] + sorted((PRETRAINED_DIR / "seeds").glob("*.json"))
assert len(paths) >= 3
for path in paths:
    policy = ResidualPolicy.load(path, env)
    obs, _ = env.reset(seed=[300000, 300001])
    for _ in range(6):
        a, _ = policy.predict(obs)
        obs, *_ = env.step(a)
    assert a.shape == (2, 6) and np.all(np.isfinite(a)), path
import sys
assert not any(m.split(".")[0] in ("torch", "stable_baselines3", "train") for m in sys.modules)
print("ok", len(paths))
""")
    assert out.startswith("ok")


def test_import_blocker_blocks():
    """The blocker of the test above does block (else that test could not fail)."""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", BLOCKER + "import train.residual_env"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode != 0 and "blocked import" in proc.stderr


def test_zero_residual_with_m4_state_features_reproduces_m4_exactly():
    """With M4's state in the features and per-DOF authority (the training default), r = 0 is still M4."""
    cfg = ResidualConfig(authority=(1.5, 1.5, 1.5, 0.0, 0.0, 0.0), base_state=True)
    assert cfg.feature_dim == FEATURE_DIM + len(BASE_STATE_NAMES)
    assert_zero_policy_is_m4(cfg)


def assert_zero_policy_is_m4(cfg: ResidualConfig) -> None:
    """``ResidualPolicy.zero`` with ``cfg`` gives M4's actions and adaptive weights, bit for bit, on ``field``."""
    n = len(SEEDS)
    env_a = ROVTrackVectorEnv(n, scenario="field", autoreset_mode="disabled", **SHORT)
    env_b = ROVTrackVectorEnv(n, scenario="field", autoreset_mode="disabled", **SHORT)
    base, policy = m4(env_a), ResidualPolicy.zero(env_b, cfg)
    assert policy.actor.layers[0][0].shape[1] == cfg.feature_dim
    obs_a, _ = env_a.reset(seed=SEEDS)
    obs_b, _ = env_b.reset(seed=SEEDS)
    start = np.ones(n, dtype=bool)
    for _ in range(env_a.n_steps):
        a, _ = base.predict(obs_a, episode_start=start)
        b, _ = policy.predict(obs_b, episode_start=start)
        assert np.array_equal(a, b)
        start = np.zeros(n, dtype=bool)
        obs_a, *_ = env_a.step(a)
        obs_b, *_ = env_b.step(b)
    assert np.array_equal(base.weights, policy.base.weights) and np.abs(base.weights).max() > 1e-3


def test_no_fuzzy_delta_is_m4_without_its_adaptive_term():
    """base + no_fuzzy_delta = M4's command with zero fuzzy weights, for M4's wound-up weights mid-episode."""
    n = len(SEEDS)
    env = ROVTrackVectorEnv(n, scenario="field", autoreset_mode="disabled", **SHORT)
    ctrl = m4(env)
    obs, _ = env.reset(seed=SEEDS)
    start = np.ones(n, dtype=bool)
    for _ in range(60):
        a, _ = ctrl.predict(obs, episode_start=start)
        start[:] = False
        obs, *_ = env.step(a)
    weights = ctrl.weights
    assert np.abs(weights).max() > 1e-3  # wound up
    state = base_state_features(ctrl, obs, weights)
    scale = np.asarray(env.action_scale)
    with_w = np.clip(ctrl.control_terms(obs, weights)["tau"] / scale, -1, 1)
    without = np.clip(ctrl.control_terms(obs, np.zeros_like(weights))["tau"] / scale, -1, 1)
    assert np.allclose(with_w + state[:, :6], without, atol=1e-9)
    assert np.abs(state[:, :6]).max() > 1e-3


MODULATION_CONFIG = ResidualConfig(authority=(0.5, 0.5, 0.5, 0.0, 0.0, 0.0), base_state=True,
                                   modulation=("gamma", "leakage", "surface", "reaching"), error_integral=True)


def test_zero_action_modulating_m4_reproduces_m4_exactly():
    """M4+RL's action mode (wrench residual + M4's parameters online + error integrals): action 0 is M4, bit for bit."""
    cfg = MODULATION_CONFIG
    assert cfg.action_dim == 3 + 24
    assert cfg.feature_dim == FEATURE_DIM + len(BASE_STATE_NAMES) + 24 + 6
    assert_zero_policy_is_m4(cfg)


def test_modulation_action_changes_m4_and_policy_follows_the_training_env():
    """A nonzero modulating actor changes M4's command; the drop-in policy follows the training env step for step."""
    n = len(SEEDS)
    cfg = MODULATION_CONFIG
    rng = np.random.default_rng(1)
    actor = NumpyActor([(rng.normal(0, 0.1, (16, cfg.feature_dim)), rng.normal(0, 0.1, 16)),
                        (rng.normal(0, 0.3, (cfg.action_dim, 16)), rng.normal(0, 0.3, cfg.action_dim))])
    venv = ResidualVecEnv(n, base=m4, config=cfg, seeds=SEEDS, scenario="field", **SHORT)
    feats = venv.reset()
    assert feats.shape == (n, cfg.feature_dim)
    raw_env = ROVTrackVectorEnv(n, scenario="field", autoreset_mode="disabled", **SHORT)
    policy, plain = ResidualPolicy(m4(raw_env), actor, cfg), m4(raw_env)
    obs, _ = raw_env.reset(seed=SEEDS)
    start = np.ones(n, dtype=bool)
    differs = False
    for _ in range(raw_env.n_steps // cfg.hold - 1):
        feats, *_ = venv.step(actor(feats).astype(np.float32))
        for _k in range(cfg.hold):
            a, _ = policy.predict(obs, episode_start=start)
            m, _ = plain.predict(obs, episode_start=start)
            differs |= not np.array_equal(a, m)
            start[:] = False
            obs, *_ = raw_env.step(a)
        assert np.array_equal(obs, venv.raw_observations)
    assert differs
    assert policy.base.modulation is not None and not np.all(policy.base.modulation == 1.0)


def test_modulation_config_validation():
    with pytest.raises(ValueError, match="modulation"):
        ResidualConfig(modulation=("gain",))
    with pytest.raises(ValueError, match="authority"):
        ResidualConfig(authority=0.0)
    cfg = ResidualConfig(authority=0.0, modulation=("reaching", "gamma"))
    assert cfg.modulation == ("gamma", "reaching") and cfg.action_dim == 12
    assert ResidualConfig.from_dict(cfg.as_dict()) == cfg
    with pytest.raises(ValueError, match="12 entries"):
        cfg.split(np.zeros((2, 6)))
    with pytest.raises(TypeError, match="set_modulation"):
        from agents.residual_features import ResidualStepper, ZeroPolicy
        ResidualStepper(ZeroPolicy(), cfg)


@pytest.mark.parametrize("activation", ["relu", "tanh", "elu"])
def test_numpy_actor_gives_a_row_the_same_bits_in_any_batch(activation):
    """An episode's actions must not depend on how the evaluation batches its seeds: a row's action is the same
    alone, in a slice and in the whole batch (a float32 BLAS product breaks this), and within float32 rounding of
    the float64 forward pass."""
    rng = np.random.default_rng(3)
    sizes = [39, 128, 128, 6]
    layers = [(rng.normal(0, 1 / np.sqrt(i), (o, i)), rng.normal(0, 0.1, o))
              for i, o in zip(sizes[:-1], sizes[1:], strict=True)]
    actor = NumpyActor(layers, activation, "clip")
    x = rng.normal(0, 1, (200, 39))
    whole = actor(x)
    for lo, hi in ((0, 1), (5, 8), (17, 81), (100, 164), (199, 200)):
        np.testing.assert_array_equal(actor(x[lo:hi]), whole[lo:hi])
    ref = x
    act = {"relu": lambda v: np.maximum(v, 0), "tanh": np.tanh, "elu": lambda v: np.where(v > 0, v, np.expm1(v))}
    for k, (w, b) in enumerate(layers):
        ref = ref @ w.T + b
        ref = act[activation](ref) if k < len(layers) - 1 else np.clip(ref, -1, 1)
    np.testing.assert_allclose(whole, ref, atol=2e-5)
    assert whole.dtype == np.float64 and np.abs(whole).max() > 0.1


def test_att_window_start_prices_the_attitude_term_from_its_own_start_and_the_rest_from_window_start():
    """With ``att_window_start`` set, a step before ``window_start`` costs the attitude log term alone (from
    ``att_window_start`` on); from ``window_start`` on it costs what the shared window costs; unset, the reward is
    the shared window's, bit for bit."""
    from train.residual_env import RewardShaping

    rng = np.random.default_rng(3)
    eta_d = rng.normal(size=(4, 6))
    eta = eta_d + rng.normal(scale=0.01, size=(4, 6))
    info = {"eta": eta, "eta_d": eta_d, "t": np.array([0.5, 2.0, 4.99, 6.0]), "diverged": np.zeros(4)}
    env_reward = -rng.random(4)
    common = {"log_weight": 0.5, "log_pos_scale": 0.002, "log_att_scale": 0.003, "log_att_weight": 3.0,
              "window_start": 5.0}
    shared = RewardShaping(**common).step_reward(env_reward, info)
    split = RewardShaping(**common, att_window_start=1.0).step_reward(env_reward, info)
    e_att = np.angle(np.exp(1j * (eta[:, 3:] - eta_d[:, 3:])))  # wrapped attitude error
    att_only = -0.5 * 3.0 * np.log1p(np.sum(e_att**2, axis=1) / 0.003**2)
    assert shared[0] == shared[1] == shared[2] == 0.0
    assert split[0] == 0.0  # before both starts
    np.testing.assert_allclose(split[1:3], att_only[1:3], rtol=1e-9)
    assert np.all(split[1:3] < 0.0)
    np.testing.assert_allclose(split[3], shared[3], rtol=1e-12)
    assert np.array_equal(RewardShaping(**common, att_window_start=None).step_reward(env_reward, info), shared)
