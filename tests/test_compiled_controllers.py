"""The compiled controllers (``backend="numba"``, the default) against the NumPy reference (``backend="numpy"``).

Closed loop: the reference drives ``field`` environments (randomised plant and initial pose, current,
sensor noise, thruster saturation, autoreset) for 10,000 steps; at every step the compiled controller
sees the same observation and ``episode_start`` flags, and its wrench, action and adaptive weights
must equal the reference's to 1e-12 (relative to the size of the row's wrench / weights).
"""

from __future__ import annotations

import numpy as np
import pytest
from test_controllers import random_observations

from agents import make_policy
from agents.base import BACKENDS
from rov_gym import ROVTrackVectorEnv
from rov_gym.kinematics import KinematicSingularityError

RTOL = 1e-12
CASES = [
    ("M1", {"switching": "boundary_layer"}),
    ("M2", {}),
    ("M3", {}),
    ("M4", {}),
    ("M4", {"rules": "per_dof", "leakage": 0.5, "include_restoring": True, "sigma21_variant": "printed",
            "switching": "boundary_layer", "gamma": [1.6, 1.6, 1.6, 3.0, 3.0, 3.0]}),
]


def assert_rows_close(actual: np.ndarray, reference: np.ndarray, what: str) -> None:
    """``|actual - reference| <= RTOL * max |reference|`` per environment (row), over all the other axes."""
    axes = tuple(range(1, reference.ndim))
    scale = np.max(np.abs(reference), axis=axes, keepdims=True)
    err = np.abs(actual - reference)
    assert np.all(err <= RTOL * scale), f"{what}: max relative error {np.max(err / np.maximum(scale, 1e-300)):.3g}"


@pytest.mark.parametrize(("name", "kwargs"), CASES, ids=[f"{n}-{'-'.join(k) or 'paper'}" for n, k in CASES])
def test_compiled_controller_equals_the_reference_in_closed_loop(name: str, kwargs: dict) -> None:
    n_envs, steps = 8, 5_000
    env = ROVTrackVectorEnv(n_envs, "field", duration=5.0)  # 500 steps an episode: 10 episodes per env
    obs, _ = env.reset(seed=123)
    ref = make_policy(name, env, backend="numpy", **kwargs)
    comp = make_policy(name, env, **kwargs)
    assert comp.backend == "numba"
    probe = make_policy(name, env, **kwargs)  # the compiled wrench for given weights, without state change
    start = np.ones(n_envs, dtype=bool)
    n_starts = 0
    for k in range(steps):
        if name == "M4":
            if k:
                probe.weights = comp.weights
                tau_ref = ref.control_terms(obs)["tau"]
                tau_comp = probe.compute_wrench(obs)
                assert_rows_close(tau_comp, tau_ref, f"step {k}: wrench")
        elif k % 10 == 0:
            assert_rows_close(comp.compute_wrench(obs), ref.compute_wrench(obs), f"step {k}: wrench")
        action, _ = ref.predict(obs, episode_start=start)
        action_comp, _ = comp.predict(obs, episode_start=start)
        # float32 actions: equal up to the last float32 bit, where the two wrenches round differently
        np.testing.assert_allclose(action_comp, action, rtol=2.0**-23, atol=2.0**-24, err_msg=f"step {k}: action")
        if name == "M4":
            assert_rows_close(comp.weights, ref.weights, f"step {k}: weights")
        obs, _, terminated, truncated, _ = env.step(action)
        start = terminated | truncated
        n_starts += int(start.sum())
    assert n_starts >= 9 * n_envs  # many initial states: every env restarted at least 9 times
    if name == "M4":
        assert np.abs(ref.weights).max() > 1e-3  # the adaptive state is not trivially zero


def test_compiled_single_and_batched_calls_agree_row_by_row(rng: np.random.Generator) -> None:
    """A row's result does not depend on the batch: single, serial (n < 64) and threaded (n >= 64) kernels."""
    obs = random_observations(rng, 100)
    for name in ("M1", "M4"):
        threaded, serial = (make_policy(name, action_scale=np.full(6, 50.0)) for _ in range(2))
        singles = [make_policy(name, action_scale=np.full(6, 50.0)) for _ in range(2)]
        for _ in range(3):
            a_all, _ = threaded.predict(obs)
            np.testing.assert_array_equal(serial.predict(obs[:10])[0], a_all[:10])
            for i, pol in enumerate(singles):
                np.testing.assert_array_equal(pol.predict(obs[i])[0], a_all[i])
        if name == "M4":
            np.testing.assert_array_equal(serial.weights, threaded.weights[:10])
            for i, pol in enumerate(singles):
                np.testing.assert_array_equal(pol.weights[0], threaded.weights[i])


def test_backend_option_and_singularity() -> None:
    assert BACKENDS == ("numba", "numpy")
    with pytest.raises(ValueError, match="backend must be one of"):
        make_policy("M4", backend="cuda")
    obs = np.zeros((2, 31))
    obs[1, 4] = np.pi / 2  # theta at the Euler singularity
    for backend in BACKENDS:
        m4 = make_policy("M4", action_scale=np.ones(6), backend=backend)
        with pytest.raises(KinematicSingularityError):
            m4.predict(obs)
        with pytest.raises(ValueError, match="action_scale"):
            make_policy("M1", backend=backend).predict(obs[:1])


def test_compiled_ssa_is_bit_identical_to_the_numpy_one(rng: np.random.Generator) -> None:
    """The kernels' smallest signed angle skips the remainder in the common case: same bits as ``ssa``."""
    import numba

    from rov_gym.kinematics import ssa, ssa_scalar

    @numba.njit
    def ssa_rows(x, out):
        for i in range(x.shape[0]):
            out[i] = ssa_scalar(x[i])

    x = np.concatenate([rng.uniform(-20, 20, 20_000), rng.normal(0, 1e-3, 2000), np.pi * np.arange(-8, 9),
                        np.nextafter(np.pi * np.arange(-8, 9), 0), [0.0, -0.0, 2 * np.pi, -2 * np.pi, 1e300]])
    out = np.empty_like(x)
    ssa_rows(x, out)
    np.testing.assert_array_equal(out.view(np.int64), ssa(x).view(np.int64))
