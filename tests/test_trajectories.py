"""Reference trajectories: analytic derivatives against finite differences, user trajectories."""

import numpy as np
import pytest

from rov_gym.trajectories import FunctionTrajectory, Helix, Setpoint, make_trajectory

T = np.linspace(0.0, 70.0, 701)


@pytest.mark.parametrize("traj", [Helix(), Helix(x_sign=1.0), Helix(radius=2.0, angular_rate=0.3), Setpoint()])
def test_derivatives_match_finite_differences(traj):
    h = 1e-5
    p, v, a = traj.evaluate(T)
    pp, vp, _ = traj.evaluate(T + h)
    pm, vm, _ = traj.evaluate(T - h)
    np.testing.assert_allclose(v, (pp - pm) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(a, (vp - vm) / (2 * h), atol=1e-7)


def test_helix_is_the_paper_helix_starting_at_the_origin():
    p, v, _ = Helix().evaluate(np.array([0.0, 100.0]))
    np.testing.assert_allclose(p[0], 0.0, atol=1e-12)
    assert p[1, 5] == pytest.approx(2 * np.pi)  # psi_d = 2 pi t / 100, continuous (not wrapped)
    assert p[1, 2] == pytest.approx(10.0)
    assert Helix(x_sign=1.0).evaluate(np.array([0.0]))[0][0, 0] == pytest.approx(10.0)
    with pytest.raises(ValueError, match="x_sign"):
        Helix(x_sign=0.5)


def test_user_trajectory_callable_and_fd_fallback():
    def pose(t):
        return np.stack([np.sin(t), t**2, 0 * t, 0 * t, 0 * t, 0.1 * t], axis=-1)

    traj = make_trajectory(pose)
    p, v, a = traj.evaluate(T[:50])
    np.testing.assert_allclose(v[:, 0], np.cos(T[:50]), atol=1e-6)
    np.testing.assert_allclose(a[:, 1], 2.0, atol=1e-3)
    exact = FunctionTrajectory(pose, velocity=lambda t: np.stack([np.cos(t), 2 * t] + [0 * t] * 3 + [0.1 + 0 * t], -1),
                               acceleration=lambda t: np.stack([-np.sin(t), 2 + 0 * t] + [0 * t] * 4, -1))
    np.testing.assert_allclose(exact.evaluate(T)[2][:, 0], -np.sin(T))
    with pytest.raises(ValueError, match="pose"):
        FunctionTrajectory(lambda t: np.zeros(t.shape + (5,))).evaluate(T)


def test_unknown_trajectory_lists_valid_names():
    with pytest.raises(ValueError, match=r"valid names: \['helix', 'setpoint'\]"):
        make_trajectory("circle")
