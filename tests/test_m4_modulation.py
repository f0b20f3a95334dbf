"""M4's online modulation (``PredefinedTimeFuzzySMC.set_modulation``): the input ``M4+RL`` acts through.

* identity multipliers give the paper's M4 bit for bit (actions and adaptive weights), compiled and NumPy;
* a modulation means what it says: gamma_scale 0 freezes the weights, the surface / reaching scales equal M4 built
  with ``tcs`` / ``tcr`` divided by them, the added leakage equals M4 built with that leakage;
* the compiled law equals the NumPy reference under a random, changing modulation;
* bad input is refused, naming the row.
"""

from __future__ import annotations

import numpy as np
import pytest

from agents import make_policy
from agents.m4 import MODULATION_NAMES
from rov_gym import ROVTrackVectorEnv

N_ENVS, STEPS = 4, 400


def _rollout(policy, modulation_for_step=None, n_envs: int = N_ENVS, steps: int = STEPS, driver=None):
    """Actions and final weights of ``policy`` on a ``field`` rollout driven by ``driver`` (default: ``policy``)."""
    env = ROVTrackVectorEnv(n_envs, "field", duration=2.0)
    obs, _ = env.reset(seed=7)
    start = np.ones(n_envs, dtype=bool)
    actions = []
    for k in range(steps):
        if modulation_for_step is not None:
            policy.set_modulation(modulation_for_step(k))
        a, _ = policy.predict(obs, episode_start=start)
        actions.append(a)
        if driver is not None:
            a, _ = driver.predict(obs, episode_start=start)
        obs, _, term, trunc, _ = env.step(a)
        start = term | trunc
    return np.array(actions), policy.weights


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_identity_modulation_is_m4_bit_for_bit(backend: str) -> None:
    env = ROVTrackVectorEnv(N_ENVS, "field")
    plain = make_policy("M4", env, backend=backend)
    modulated = make_policy("M4", env, backend=backend)
    identity = modulated.identity_modulation(N_ENVS)
    a0, w0 = _rollout(plain)
    a1, w1 = _rollout(modulated, lambda k: identity)
    assert np.abs(w0).max() > 1e-3  # the adaptation is active
    np.testing.assert_array_equal(a1, a0)
    np.testing.assert_array_equal(w1, w0)
    modulated.set_modulation(None)
    assert modulated.modulation is None


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_modulation_rows_equal_the_corresponding_m4_options(backend: str) -> None:
    env = ROVTrackVectorEnv(N_ENVS, "field")
    for row, value, options in [("surface_scale", 2.0, {"tcs": env.tc / 2.0}),
                                ("reaching_scale", 0.5, {"tcr": env.tc / 0.5}),
                                ("leakage", 0.7, {"leakage": 0.7}),
                                ("gamma_scale", 0.25, {"gamma": 0.4})]:
        reference = make_policy("M4", env, backend=backend, **options)
        modulated = make_policy("M4", env, backend=backend)
        mod = modulated.identity_modulation(N_ENVS)
        mod[:, MODULATION_NAMES.index(row)] = value
        # both driven by the same plain M4, so they see the same states
        a_ref, w_ref = _rollout(reference, driver=make_policy("M4", env))
        a_mod, w_mod = _rollout(modulated, lambda k, mod=mod: mod, driver=make_policy("M4", env))
        np.testing.assert_allclose(w_mod, w_ref, rtol=1e-9, atol=1e-12, err_msg=row)
        np.testing.assert_allclose(a_mod, a_ref, rtol=0, atol=1e-6, err_msg=row)  # float32 actions
        assert np.abs(w_ref).max() > 1e-3


def test_zero_gamma_scale_freezes_the_weights() -> None:
    env = ROVTrackVectorEnv(N_ENVS, "field")
    m4 = make_policy("M4", env)
    _rollout(m4, None, steps=100)
    frozen = m4.weights
    mod = m4.identity_modulation(N_ENVS)
    mod[:, MODULATION_NAMES.index("gamma_scale")] = 0.0
    m4.set_modulation(mod)
    obs, _ = env.reset(seed=3)
    for _ in range(50):
        a, _ = m4.predict(obs)
        obs, *_ = env.step(a)
    np.testing.assert_array_equal(m4.weights, frozen)


def test_compiled_modulation_equals_the_numpy_reference() -> None:
    env = ROVTrackVectorEnv(N_ENVS, "field")
    rng = np.random.default_rng(0)
    mods = np.stack([np.stack([rng.uniform(0, 2, (N_ENVS, 6)), rng.uniform(0, 2, (N_ENVS, 6)),
                               2.0 ** rng.uniform(-2, 2, (N_ENVS, 6)), 2.0 ** rng.uniform(-2, 2, (N_ENVS, 6))], axis=1)
                     for _ in range(STEPS // 10)])
    ref, comp = make_policy("M4", env, backend="numpy"), make_policy("M4", env)
    a_ref, w_ref = _rollout(ref, lambda k: mods[k // 10], driver=make_policy("M4", env))
    a_comp, w_comp = _rollout(comp, lambda k: mods[k // 10], driver=make_policy("M4", env))
    np.testing.assert_allclose(w_comp, w_ref, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(a_comp, a_ref, rtol=0, atol=1e-6)  # float32 actions
    assert np.abs(w_ref).max() > 1e-3


def test_bad_modulation_is_refused_naming_the_row() -> None:
    env = ROVTrackVectorEnv(2, "field")
    m4 = make_policy("M4", env)
    with pytest.raises(ValueError, match="shape"):
        m4.set_modulation(np.ones((2, 3, 6)))
    bad = m4.identity_modulation(2)
    bad[1, MODULATION_NAMES.index("surface_scale"), 2] = 0.0
    with pytest.raises(ValueError, match="surface_scale"):
        m4.set_modulation(bad)
    bad = m4.identity_modulation(2)
    bad[0, MODULATION_NAMES.index("leakage"), 0] = np.nan
    with pytest.raises(ValueError, match="leakage"):
        m4.set_modulation(bad)
    m4.set_modulation(m4.identity_modulation(3))
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="3 environments"):
        m4.predict(obs)
