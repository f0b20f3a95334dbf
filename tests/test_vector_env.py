"""The native vector env: N single envs to 1e-9, autoreset modes, make_vec, the SB3 adapter."""

import copy
import time

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector.vector_env import AutoresetMode

from rov_gym import ENV_ID, ROVTrackEnv, ROVTrackVectorEnv

FIELD_SHORT = {"scenario": "field", "duration": 0.6}  # 60 steps of 10 ms: several episodes per test


def run_singles(n, seed, actions, **kw):
    """N single envs, reset with seed + i, then auto-reset Gymnasium's NEXT_STEP way."""
    envs = [ROVTrackEnv(**kw) for _ in range(n)]
    obs = np.array([e.reset(seed=seed + i)[0] for i, e in enumerate(envs)])
    done = np.zeros(n, dtype=bool)
    out = [(obs, np.zeros(n), done.copy(), done.copy())]
    for a in actions:
        step = []
        for i, e in enumerate(envs):
            if done[i]:
                step.append((e.reset()[0], 0.0, False, False))
            else:
                o, r, te, tr, _ = e.step(a[i])
                step.append((o, r, te, tr))
        o, r, te, tr = (np.array(x) for x in zip(*step, strict=True))
        done = te | tr
        out.append((o, r, te, tr))
    return out


def run_vector(n, seed, actions, **kw):
    venv = ROVTrackVectorEnv(n, **kw)
    obs, _ = venv.reset(seed=seed)
    out = [(obs, np.zeros(n), np.zeros(n, bool), np.zeros(n, bool))]
    for a in actions:
        o, r, te, tr, _ = venv.step(a)
        out.append((o, r, te, tr))
    return out


@pytest.mark.parametrize("n", [3, 70])  # 70 >= the threshold of the threaded kernel
def test_vector_env_reproduces_single_envs(n, rng):
    actions = rng.uniform(-1, 1, (130, n, 6))
    singles = run_singles(n, 11, actions, **FIELD_SHORT)
    vector = run_vector(n, 11, actions, **FIELD_SHORT)
    n_done = 0
    for (so, sr, ste, str_), (vo, vr, vte, vtr) in zip(singles, vector, strict=True):
        # The issue asks for 1e-9; the kernels are strict IEEE and per-environment, so it is exact,
        # also for the threaded kernel (n = 70) against the serial one (single envs).
        np.testing.assert_array_equal(vo, so)
        np.testing.assert_array_equal(vr, sr)
        np.testing.assert_array_equal(vte, ste)
        np.testing.assert_array_equal(vtr, str_)
        n_done += int(vtr.sum())
    assert n_done >= 2 * n  # the comparison spans auto-resets


def test_vector_env_with_divergence_matches_singles(rng):
    kw = {"scenario": "paper-example-1", "duration": 0.3, "max_speed": 0.05}
    actions = np.ones((400, 4, 6)) * np.array([1, 0.5, 0.2, 0.0])[:, None]
    singles = run_singles(4, 0, actions, **kw)
    vector = run_vector(4, 0, actions, **kw)
    assert any(v[2].any() for v in vector)
    for s, v in zip(singles, vector, strict=True):
        for a, b in zip(s, v, strict=True):
            np.testing.assert_allclose(np.asarray(b, float), np.asarray(a, float), atol=1e-9)


def test_make_vec_uses_native_entry_point():
    venv = gym.make_vec(ENV_ID, num_envs=8, vectorization_mode="vector_entry_point", scenario="paper-example-2")
    assert isinstance(venv.unwrapped, ROVTrackVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = venv.reset(seed=0)
    assert obs.shape == (8, 31) and venv.action_space.shape == (8, 6)
    obs, r, te, tr, info = venv.step(np.zeros((8, 6), np.float32))
    assert r.shape == (8,) and info["tau_applied"].shape == (8, 6) and info["_eta"].all()


def test_same_step_autoreset_puts_final_obs():
    kw = {"scenario": "paper-example-1", "dt": 0.01, "duration": 0.05}
    venv = ROVTrackVectorEnv(2, autoreset_mode="same_step", **kw)
    single = ROVTrackEnv(**kw)
    venv.reset(seed=5)
    single.reset(seed=5)
    a = np.full((2, 6), 1e-4)
    for _ in range(5):
        obs, r, te, tr, info = venv.step(a)
        s_obs, s_r, *_ = single.step(a[0])
    assert tr.all() and not te.any() and info["_final_obs"].all()
    np.testing.assert_allclose(info["final_obs"][0], s_obs, atol=1e-12)
    assert info["final_info"]["t"][0] == pytest.approx(0.05)
    assert obs[0, 30] == 0.0 and r[0] == pytest.approx(s_r)  # the reset observation is returned


def test_disabled_autoreset_and_reset_mask():
    venv = ROVTrackVectorEnv(3, autoreset_mode=AutoresetMode.DISABLED, scenario="paper-example-1", dt=0.01,
                             duration=0.03)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.DISABLED
    venv.reset(seed=0)
    for _ in range(3):
        obs, _, _, tr, _ = venv.step(np.full((3, 6), 1e-4))
    assert tr.all()
    obs, _ = venv.reset(options={"reset_mask": np.array([True, False, True])})
    assert obs[0, 30] == 0.0 and obs[2, 30] == 0.0 and obs[1, 30] == pytest.approx(0.03)
    with pytest.raises(ValueError, match="reset_mask must be a bool array"):
        venv.reset(options={"reset_mask": np.array([1, 0, 1])})


def test_vector_bad_input():
    with pytest.raises(ValueError, match="num_envs must be an integer >= 1"):
        ROVTrackVectorEnv(0)
    with pytest.raises(ValueError, match="autoreset_mode must be one of"):
        ROVTrackVectorEnv(2, autoreset_mode="sometimes")
    venv = ROVTrackVectorEnv(2)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((2, 6)))
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 6\)"):
        venv.step(np.zeros((3, 6)))
    with pytest.raises(ValueError, match="finite"):
        venv.step(np.full((2, 6), np.inf))
    with pytest.raises(ValueError, match="seed must be an int or a sequence of 2 seeds"):
        venv.reset(seed=[1, 2, 3])


def test_per_env_seed_list_matches_singles():
    venv = ROVTrackVectorEnv(3, scenario="field")
    obs, _ = venv.reset(seed=[100000, 5, 77])
    for i, s in enumerate([100000, 5, 77]):
        np.testing.assert_array_equal(obs[i], ROVTrackEnv("field").reset(seed=s)[0])


def test_sb3_adapter_terminal_observation_and_training():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from rov_gym.sb3 import ROVTrackVecEnv

    kw = {"scenario": "paper-example-1", "dt": 0.01, "duration": 0.05}
    venv = ROVTrackVecEnv(2, **kw)
    assert venv.get_attr("dt") == [0.01, 0.01]
    venv.seed(3)
    obs = venv.reset()
    single = ROVTrackEnv(**kw)
    np.testing.assert_array_equal(obs[1], single.reset(seed=4)[0])
    for _ in range(5):
        obs, r, done, infos = venv.step(np.zeros((2, 6)))
        s_obs, *_ = single.step(np.zeros(6))
    assert done.all() and infos[1]["TimeLimit.truncated"]
    np.testing.assert_allclose(infos[1]["terminal_observation"], s_obs)
    assert obs[1, 30] == 0.0
    model = PPO("MlpPolicy", VecMonitor(venv), n_steps=16, batch_size=16, n_epochs=1, seed=0)
    model.learn(64)
    assert model.num_timesteps >= 64


@pytest.mark.parametrize("mode", ["next_step", "same_step", "disabled"])
def test_returned_arrays_are_never_written_again(mode, rng):
    """Observations and infos are handed out without a copy: the simulator must never write them afterwards
    (across steps, autoresets, masked resets), and a loop that drops them lets it recycle their memory."""
    venv = ROVTrackVectorEnv(3, autoreset_mode=mode, **FIELD_SHORT)
    single = ROVTrackEnv(**FIELD_SHORT)
    kept, copies = [], []

    def keep(out):
        kept.append(out)
        copies.append(copy.deepcopy(out))

    keep(venv.reset(seed=1))
    keep(single.reset(seed=1))
    for k in range(150):
        keep(venv.step(rng.uniform(-1, 1, (3, 6))))
        out = single.step(rng.uniform(-1, 1, 6))
        keep(out)
        if out[2] or out[3]:
            keep(single.reset())
        if mode == "disabled" and k % 20 == 19:
            keep(venv.reset(options={"reset_mask": np.array([True, False, True])}))
    for out, snapshot in zip(kept, copies, strict=True):
        for a, b in zip(out, snapshot, strict=True):
            if isinstance(a, dict):
                for key in a:
                    if key in ("final_obs", "final_info"):
                        continue
                    np.testing.assert_array_equal(a[key], b[key], err_msg=key)
            else:
                np.testing.assert_array_equal(a, b)
    # a rebinding loop alternates between two buffers
    seen = set()
    for _ in range(6):
        obs, *_ = venv.step(np.zeros((3, 6)))
        seen.add(id(obs))
    assert len(seen) == 2


def _observations_with_kernel(make_venv, kernel, force, steps: int) -> np.ndarray:
    """The observations of ``steps`` seeded random-action steps (from reset, seed 3) of ``make_venv()`` with its
    compiled step ``kernel(venv)`` forced to ``force`` ("serial", "threaded" or ``None``: chosen by speed)."""
    venv = make_venv()
    kernel(venv).force = force
    obs, _ = venv.reset(seed=3)
    out = [obs]
    for a in np.random.default_rng(0).uniform(-1, 1, (steps, venv.num_envs, 6)):
        out.append(venv.step(a)[0])
    return np.array(out)


def test_the_ocean_kernels_serial_and_threaded_give_the_same_bits():
    """Everything on (``ocean-fault``: current, waves, navigation, a thruster fault) through the one compiled
    call per step, split in chunks across threads or not."""
    def kernel(venv):
        return venv.sim.ocean._step_kernel

    runs = {force: _observations_with_kernel(lambda: ROVTrackVectorEnv(70, scenario="ocean-fault", duration=0.6),
                                             kernel, force, 70) for force in ("serial", "threaded")}
    np.testing.assert_array_equal(runs["serial"], runs["threaded"])


@pytest.mark.parametrize("force", ["serial", "threaded"])
def test_bool_infos_are_the_info_block_flags(force):
    """``sensor_valid``, ``fault_active`` and ``thruster_stuck`` are the info block's columns > 0.5 (one compiled
    pass over the rows, either version), with a fault active and sensors dropping out in some environments."""
    venv = ROVTrackVectorEnv(70, scenario="ocean-fault")
    venv._flag_kernel.force = force
    venv.reset(seed=5)
    seen = {key: False for key in ("sensor_valid", "fault_active", "thruster_stuck")}
    for k in range(1500):
        infos = venv.step(np.zeros((70, 6)))[4]
        if k % 50:
            continue
        block = venv.sim.last_info
        for key in seen:
            expected = block[:, venv.sim.info_slices[key]] > 0.5
            assert infos[key].dtype == bool and infos[key].shape == expected.shape
            np.testing.assert_array_equal(infos[key], expected)
            seen[key] |= bool(expected.any()) and not bool(expected.all())
    # sensor validity and the fault flag both set and unset somewhere: the comparison can fail (no thruster sticks
    # in ocean-fault's episodes, so thruster_stuck is all False, compared all the same)
    assert seen["sensor_valid"] and seen["fault_active"], seen


def test_serial_and_threaded_kernels_are_bit_identical_and_chosen_by_speed(rng):
    """The simulator picks its serial or threaded kernel by measured speed: both must give the same bits."""
    from rov_gym.kernel_dispatch import SerialOrThreaded

    runs = {force: _observations_with_kernel(lambda: ROVTrackVectorEnv(70, **FIELD_SHORT),
                                             lambda venv: venv.sim._step_kernel, force, 130)
            for force in ("serial", "threaded", None)}
    np.testing.assert_array_equal(runs["serial"], runs["threaded"])
    np.testing.assert_array_equal(runs[None], runs["serial"])
    # the chooser: a version that is slower loses its turn, and is probed again later
    calls = []

    def fast(x):
        calls.append("fast")
        return x

    def slow(x):
        calls.append("slow")
        time.sleep(2e-3)
        return x

    chooser = SerialOrThreaded(slow, fast, probe_every=8)
    assert [chooser(1000, i) for i in range(200)] == list(range(200))
    assert chooser.using_threads and calls.count("fast") > 180 and 3 <= calls.count("slow") <= 12
    assert chooser(10, 0) == 0 and calls[-1] == "slow"  # small batches: always the serial version
