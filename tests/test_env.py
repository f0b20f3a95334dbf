"""ROVTrack-v0: API conformance, seeding, episode ends, bad input, rendering."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import rov_gym
from rov_gym import ENV_ID, OBS_DIM, ROVTrackEnv, available_scenarios, split_observation

REGISTERED_IDS = sorted(k for k in gym.registry if k.startswith("ROVTrack"))
SHORT = {"duration": 0.5}


def test_registered_once_and_idempotent():
    assert ENV_ID in gym.registry
    spec = gym.spec(ENV_ID)
    assert spec.entry_point == "rov_gym.env:ROVTrackEnv"
    assert spec.vector_entry_point == "rov_gym.vector_env:ROVTrackVectorEnv"
    rov_gym.register_envs()  # no error, no duplicate
    assert gym.spec(ENV_ID) is spec


@pytest.mark.parametrize("env_id", REGISTERED_IDS)
@pytest.mark.parametrize("scenario", available_scenarios())
def test_gymnasium_and_sb3_checkers_pass(env_id, scenario):
    env = gym.make(env_id, scenario=scenario)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=True)
    env.close()


def test_checker_with_rendering():
    env = gym.make(ENV_ID, scenario="paper-example-1", render_mode="rgb_array", dt=0.01, duration=0.2)
    check_env(env.unwrapped)
    env.reset(seed=0)
    for _ in range(5):
        env.step(env.action_space.sample())
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0  # something was drawn
    env.close()


def test_spaces_and_observation_layout():
    env = ROVTrackEnv("paper-example-2")
    assert env.observation_space.shape == (OBS_DIM,)
    assert env.action_space.low.min() == -1 and env.action_space.high.max() == 1
    obs, info = env.reset(seed=0)
    parts = split_observation(obs)
    np.testing.assert_allclose(parts["eta"], [1, 1, 3, 0, 0, 0.4])
    np.testing.assert_allclose(parts["eta_d"], 0.0, atol=1e-12)
    np.testing.assert_allclose(parts["eta_d_dot"], [0, 0.25, 0.1, 0, 0, 2 * np.pi / 100], atol=1e-12)
    assert parts["t"] == 0.0
    obs, *_ = env.step(np.zeros(6))
    assert split_observation(obs)["t"] == pytest.approx(env.dt)


def test_same_seed_same_episode_and_different_seed_differs():
    def run(seed):
        env = ROVTrackEnv("field", duration=1.0)
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        out = [obs]
        for _ in range(100):
            obs, r, *_ = env.step(rng.uniform(-1, 1, 6))
            out.append(np.append(obs, r))
        return np.concatenate(out)

    np.testing.assert_array_equal(run(7), run(7))
    assert np.abs(run(7) - run(8)).max() > 1e-3


def test_reset_options_start_state():
    env = ROVTrackEnv("paper-example-2")
    obs, _ = env.reset(seed=0, options={"eta0": [0, 0, 1, 0.1, 0, 0], "nu0": [0.5, 0, 0, 0, 0, 0]})
    np.testing.assert_allclose(obs[:12], [0, 0, 1, 0.1, 0, 0, 0.5, 0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"eta_0": np.zeros(6)})
    with pytest.raises(ValueError, match="eta0 must be 6 finite values"):
        env.reset(options={"eta0": [0, 0, np.nan, 0, 0, 0]})


def test_truncated_at_duration():
    env = ROVTrackEnv("paper-example-1", dt=0.01, duration=0.3)
    env.reset(seed=0)
    ends = []
    for _ in range(30):
        _, _, term, trunc, info = env.step(np.zeros(6))
        ends.append((term, trunc))
    assert ends[-1] == (False, True) and not any(t or u for t, u in ends[:-1])
    assert info["t"] == pytest.approx(0.3)


def test_divergence_terminates_with_flag_and_finite_state():
    env = ROVTrackEnv("paper-example-1", max_speed=0.5)
    env.reset(seed=0)
    for _ in range(5000):
        obs, r, term, trunc, info = env.step(np.ones(6))
        if term:
            break
    assert term and info["diverged"] and not trunc
    assert np.all(np.isfinite(obs)) and np.isfinite(r)
    assert r < -env.scenario.reward.divergence_penalty


def test_pitch_singularity_terminates():
    env = ROVTrackEnv("paper-example-1", wrench_limit=(200, 200, 200, 50, 50, 50), max_pitch=1.3)
    env.reset(seed=0, options={"eta0": [0, 0, 0, 0, 1.25, 0]})
    a = np.zeros(6)
    a[4] = 1.0
    for _ in range(2000):
        obs, _, term, _, info = env.step(a)
        if term:
            break
    assert term and info["pitch_singular"] and info["diverged"]
    assert abs(obs[4]) <= 1.3 + 1e-9


def test_bad_input_errors_name_the_parameter():
    with pytest.raises(ValueError, match=r"unknown scenario 'nope'; valid names: \['field', .*'paper-example-1'"):
        ROVTrackEnv("nope")
    with pytest.raises(ValueError, match="dt must be finite and > 0"):
        ROVTrackEnv("paper-example-2", dt=0.0)
    with pytest.raises(ValueError, match="duration must be finite and > 0"):
        ROVTrackEnv("paper-example-2", duration=-1.0)
    with pytest.raises(ValueError, match="unknown scenario field"):
        ROVTrackEnv("paper-example-2", time_step=0.1)
    with pytest.raises(ValueError, match="substeps"):
        ROVTrackEnv("paper-example-2", substeps=0)
    with pytest.raises(ValueError, match="unknown vehicle"):
        ROVTrackEnv("paper-example-2", vehicle="nautilus")
    with pytest.raises(ValueError, match="unknown actuator 'jet'; valid names"):
        ROVTrackEnv("paper-example-2", actuator="jet")
    with pytest.raises(ValueError, match="render_mode"):
        ROVTrackEnv("paper-example-2", render_mode="ascii")
    env = ROVTrackEnv("paper-example-2")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(6,\)"):
        env.step(np.zeros(5))
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(np.array([0, 0, np.nan, 0, 0, 0]))


def test_action_wrench_conversion_and_ideal_actuator():
    env = ROVTrackEnv("paper-example-1", wrench_limit=(100, 100, 100, 10, 10, 10))
    np.testing.assert_allclose(env.action_scale, [100, 100, 100, 10, 10, 10])
    tau = np.array([20, -30, 5, 1, -2, 3.0])
    a = env.wrench_to_action(tau)
    np.testing.assert_allclose(env.action_to_wrench(a), tau)
    env.reset(seed=0)
    _, _, _, _, info = env.step(a.astype(np.float32))
    np.testing.assert_allclose(info["tau_request"], tau, rtol=1e-6)
    np.testing.assert_allclose(info["tau_applied"], tau, rtol=1e-6)
    assert not info["saturated"]
    _, _, _, _, info = env.step(np.ones(6))
    np.testing.assert_allclose(info["tau_applied"], env.action_scale)


@pytest.mark.parametrize("actuator", ["benzon", "t200"])
def test_thrusters_lag_saturate_and_have_unit_dc_gain(actuator):
    env = ROVTrackEnv("paper-example-1", actuator=actuator, dt=0.002)
    env.reset(seed=0)
    tau = np.array([10.0, 0, 0, 0, 0, 0])
    a = env.wrench_to_action(tau)
    _, _, _, _, first = env.step(a)
    assert abs(first["tau_applied"][0]) < 0.9 * tau[0]  # the thrusters lag
    for _ in range(400):
        _, _, _, _, info = env.step(a)
    np.testing.assert_allclose(info["tau_applied"], tau, atol=1e-3 * tau[0])  # unity DC gain
    _, _, _, _, info = env.step(np.ones(6))  # all DOF at full scale at once: thrusters saturate
    assert info["saturated"]
    # the action scale is reachable in each DOF alone, without saturation
    for dof in range(6):
        env.reset(seed=0)
        a = np.zeros(6)
        a[dof] = 0.999
        assert not env.step(a)[4]["saturated"]


def test_user_trajectory_object():
    from rov_gym.trajectories import Setpoint

    env = ROVTrackEnv("paper-example-2", trajectory=Setpoint(target=(2, 0, 1, 0, 0, 0)))
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(split_observation(obs)["eta_d"], [2, 0, 1, 0, 0, 0])


@pytest.mark.parametrize("rate", [0.5, 60.0])  # 60 rad/s x 1 ms puts the stage increment past TRIG_SHIFT_MAX
def test_step_is_rk4_of_the_textbook_model(rate):
    """One env step == RK4 of the matrix-form equations, zero-order hold (ideal actuator, with current)."""
    from rov_gym.kinetics import state_derivative_reference

    kw = {"wrench_limit": (200, 200, 200, 50, 50, 50), "current_ned": (0.2, -0.1, 0.05), "max_speed": 100.0}
    env = ROVTrackEnv("paper-example-1", substeps=3, **kw)
    eta0 = np.array([0.3, -0.2, 1.0, 0.4, -0.3, 2.5])
    nu0 = np.array([0.5, -0.3, 0.2, rate, -0.7 * rate, 0.4 * rate])
    env.reset(seed=0, options={"eta0": eta0, "nu0": nu0})
    a = np.array([0.3, -0.2, 0.1, 0.05, -0.1, 0.2])
    _, _, _, _, info = env.step(a)
    tau = a * env.action_scale
    x, h = np.concatenate([eta0, nu0]), env.dt / 3

    def f(s):
        return np.concatenate(state_derivative_reference(s[:6], s[6:], tau, params=env.vehicle,
                                                         current_ned=np.array(kw["current_ned"])))

    for _ in range(3):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(np.concatenate([info["eta"], info["nu"]]), x, rtol=1e-12, atol=1e-12)


def _info_copy(info):
    return {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in info.items()}


def _assert_info_equal(a, b):
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.mark.parametrize("scenario", ["field", "ocean-fault"])
def test_single_env_reuses_its_info_dicts_only_when_nobody_holds_them(scenario):
    """The env reuses the info dict of the step before last (and the buffers its arrays view) when the caller has
    dropped it; whatever the caller kept (the dict, an array in it, a view of one, a flag array) never changes."""
    env = ROVTrackEnv(scenario)
    env.reset(seed=3)
    a = np.full(6, 0.05, dtype=np.float32)
    ids = []
    for _ in range(6):  # a loop that rebinds info: two dicts, alternating
        info = env.step(a)[4]
        ids.append(id(info))
    assert len(set(ids[2:])) == 2 and ids[2] == ids[4] and ids[3] == ids[5]
    kept_dict = env.step(a)[4]
    expect_dict = _info_copy(kept_dict)
    kept_array = env.step(a)[4]["eta"]
    expect_array = kept_array.copy()
    kept_view = env.step(a)[4]["nu"][2:5]
    expect_view = kept_view.copy()
    flag_key = "sensor_valid" if "sensor_valid" in expect_dict else None
    if flag_key:
        kept_flags = env.step(a)[4][flag_key]
        expect_flags = kept_flags.copy()
        assert kept_flags.dtype == bool
    mutated = env.step(a)[4]
    mutated["extra"] = 1  # a wrapper's key: the dict is the caller's from now on
    for _ in range(8):
        info = env.step(a)[4]
        assert "extra" not in info
    _assert_info_equal(kept_dict, expect_dict)
    np.testing.assert_array_equal(kept_array, expect_array)
    np.testing.assert_array_equal(kept_view, expect_view)
    if flag_key:
        np.testing.assert_array_equal(kept_flags, expect_flags)
    assert mutated["extra"] == 1


def test_reused_info_dicts_hold_the_same_values_as_fresh_ones():
    """Two envs on the same seed, one caller keeping every info (fresh dicts each step), one rebinding (reused
    dicts): the same values and types at every step, the true state included."""
    envs = [ROVTrackEnv("ocean-fault"), ROVTrackEnv("ocean-fault")]
    for env in envs:
        env.reset(seed=11)
    kept = []
    a = np.full(6, -0.1, dtype=np.float32)
    for _ in range(50):
        kept.append(envs[0].step(a)[4])
        info = envs[1].step(a)[4]
        _assert_info_equal(kept[-1], info)
        assert {k: type(v) for k, v in kept[-1].items()} == {k: type(v) for k, v in info.items()}
        np.testing.assert_array_equal(info["eta"], envs[1].sim.state[0, :6])
    assert len({id(i) for i in kept}) == 50
