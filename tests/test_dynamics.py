"""Physics invariants of the Fossen model: skew symmetry, passivity, J_dot, kernel == textbook."""

import numpy as np
import pytest

from rov_gym import load_vehicle
from rov_gym.kinematics import KinematicSingularityError, jacobian, jacobian_dot_nu, solve_jacobian, ssa
from rov_gym.kinetics import (
    added_mass_coriolis,
    kinetic_energy,
    restoring_forces,
    rigid_body_coriolis,
    state_derivative,
    state_derivative_reference,
)

VEHICLES = ["bluerov2", "bluerov2_cg0", "bluerov2_heavy"]


def random_states(rng, n, angle=1.2):
    eta = np.concatenate([rng.uniform(-10, 10, (n, 3)), rng.uniform(-angle, angle, (n, 3))], axis=1)
    nu = rng.uniform(-1.5, 1.5, (n, 6))
    return eta, nu


@pytest.mark.parametrize("name", VEHICLES)
def test_coriolis_matrices_are_skew_symmetric(name, rng):
    v = load_vehicle(name)
    _, nu = random_states(rng, 50)
    for C in (rigid_body_coriolis(v, nu), added_mass_coriolis(v, nu)):
        assert C.shape == (50, 6, 6)
        np.testing.assert_allclose(C, -np.swapaxes(C, -1, -2), atol=1e-12)
        # and so nu^T C nu = 0: Coriolis forces do no work
        np.testing.assert_allclose(np.einsum("ni,nij,nj->n", nu, C, nu), 0.0, atol=1e-10)


@pytest.mark.parametrize("name", VEHICLES)
def test_coriolis_is_not_trivially_zero(name, rng):
    v = load_vehicle(name)
    _, nu = random_states(rng, 5)
    assert np.abs(rigid_body_coriolis(v, nu)).max() > 1e-2
    assert np.abs(added_mass_coriolis(v, nu)).max() > 1e-2


@pytest.mark.parametrize("name", VEHICLES)
def test_kinetic_energy_never_increases_without_input(name, rng):
    """No input, no current, no restoring forces: dE/dt = -nu^T D nu <= 0."""
    v = load_vehicle(name).replace(r_g=np.zeros(3), r_b=np.zeros(3))
    v = v.replace(buoyancy=v.weight)
    eta, nu = random_states(rng, 40)
    dt = 1e-3
    energy = [kinetic_energy(v, nu)]
    for _ in range(2000):
        # RK4 on (eta, nu)
        def f(e, n):
            return state_derivative(e, n, np.zeros_like(n), params=v)

        k1 = f(eta, nu)
        k2 = f(eta + 0.5 * dt * k1[0], nu + 0.5 * dt * k1[1])
        k3 = f(eta + 0.5 * dt * k2[0], nu + 0.5 * dt * k2[1])
        k4 = f(eta + dt * k3[0], nu + dt * k3[1])
        eta = eta + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        nu = nu + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        energy.append(kinetic_energy(v, nu))
    energy = np.array(energy)
    assert np.all(np.diff(energy, axis=0) <= 1e-12 * energy[:-1] + 1e-15)
    assert np.all(energy[-1] < 0.5 * energy[0])  # damping really dissipates


def test_energy_rate_equals_damping_power(rng):
    """dE/dt = nu^T M nu_dot = -nu^T D(nu) nu exactly (Coriolis terms cancel)."""
    v = load_vehicle("bluerov2").replace(r_g=np.zeros(3))
    v = v.replace(buoyancy=v.weight)
    eta, nu = random_states(rng, 30)
    _, nu_dot = state_derivative(eta, nu, np.zeros_like(nu), params=v)
    e_dot = np.einsum("ni,ij,nj->n", nu, v.mass_matrix, nu_dot)
    damping_power = -np.sum((v.linear_damping + v.quadratic_damping * np.abs(nu)) * nu * nu, axis=1)
    np.testing.assert_allclose(e_dot, damping_power, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("name", VEHICLES)
@pytest.mark.parametrize("current", [None, (0.3, -0.2, 0.1)])
def test_compiled_kernel_matches_textbook_matrices(name, current, rng):
    eta, nu = random_states(rng, 64)
    tau = rng.uniform(-50, 50, (64, 6))
    fast = state_derivative(eta, nu, tau, params=name, current_ned=current)
    ref = state_derivative_reference(eta, nu, tau, params=name, current_ned=current)
    for a, b in zip(fast, ref, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10)


def test_state_derivative_accepts_any_leading_shape(rng):
    eta = rng.uniform(-0.5, 0.5, (2, 3, 6))
    nu = rng.uniform(-0.5, 0.5, (2, 3, 6))
    tau = np.zeros(6)
    eta_dot, nu_dot = state_derivative(eta, nu, tau)
    assert eta_dot.shape == nu_dot.shape == (2, 3, 6)
    single = state_derivative(eta[1, 2], nu[1, 2], tau)
    np.testing.assert_allclose(nu_dot[1, 2], single[1], rtol=1e-14)
    with pytest.raises(ValueError, match="tau must have shape"):
        state_derivative(eta, nu, np.zeros(5))


def test_restoring_forces_known_values():
    """Upright and at rest: only the net buoyancy acts, (W - B) along body z."""
    v = load_vehicle("bluerov2")
    g = restoring_forces(v, np.zeros(6))
    np.testing.assert_allclose(g, [0, 0, -(v.weight - v.buoyancy), 0, 0, 0], atol=1e-12)
    # rolled by phi: the CG below the CB gives a righting moment K = z_g W sin(phi)
    phi = 0.3
    g = restoring_forces(v, np.array([0, 0, 0, phi, 0, 0]))
    assert g[3] == pytest.approx(v.r_g[2] * v.weight * np.cos(0) * np.sin(phi))
    assert g[3] > 0  # with positive z_g the moment opposes the roll in M nu_dot = -g


def test_jacobian_dot_nu_matches_finite_differences(rng):
    eta, nu = random_states(rng, 100)
    nu_dot = rng.uniform(-1, 1, (100, 6))
    h = 1e-6
    # d/dt (J(eta) nu) = J_dot nu + J nu_dot along eta_dot = J nu
    def jnu(s):
        e = eta + s * np.einsum("nij,nj->ni", jacobian(eta), nu)
        return np.einsum("nij,nj->ni", jacobian(e), nu + s * nu_dot)

    fd = (jnu(h) - jnu(-h)) / (2 * h)
    analytic = jacobian_dot_nu(eta, nu) + np.einsum("nij,nj->ni", jacobian(eta), nu_dot)
    np.testing.assert_allclose(analytic, fd, rtol=1e-6, atol=1e-6)


def test_solve_jacobian_inverts(rng):
    eta, nu = random_states(rng, 20)
    x = np.einsum("nij,nj->ni", jacobian(eta), nu)
    np.testing.assert_allclose(solve_jacobian(eta, x), nu, atol=1e-10)


def test_pitch_singularity_is_reported():
    with pytest.raises(KinematicSingularityError, match="theta"):
        jacobian(np.array([0, 0, 0, 0, np.pi / 2, 0]))


def test_ssa_range():
    a = np.linspace(-20, 20, 1001)
    w = ssa(a)
    assert np.all((w >= -np.pi) & (w < np.pi))
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)


def test_bad_vehicle_parameters_name_the_parameter():
    v = load_vehicle("bluerov2")
    with pytest.raises(ValueError, match="mass"):
        v.replace(mass=-1.0)
    with pytest.raises(ValueError, match="added_mass"):
        v.replace(added_mass=-v.added_mass)
    with pytest.raises(ValueError, match="inertia"):
        v.replace(inertia=np.array([0.16, 0.0, 0.16]))
    with pytest.raises(ValueError, match="unknown vehicle 'nope'; valid names"):
        load_vehicle("nope")


@pytest.mark.parametrize("name", VEHICLES)
def test_compiled_coriolis_force_equals_matrix_form(name, rng):
    from rov_gym.kinetics import coriolis_force, coriolis_matrix

    v = load_vehicle(name)
    _, nu = random_states(rng, 30)
    for M in (v.rigid_body_mass_matrix, v.added_mass_matrix, np.diag(np.diag(v.mass_matrix))):
        np.testing.assert_allclose(coriolis_force(M, nu), np.einsum("nij,nj->ni", coriolis_matrix(M, nu), nu),
                                   rtol=1e-12, atol=1e-12)


def test_compiled_eta_dot_equals_jacobian_matrix(rng):
    from rov_gym.kinematics import eta_dot

    eta, nu = random_states(rng, 40)
    np.testing.assert_allclose(eta_dot(eta, nu), np.einsum("nij,nj->ni", jacobian(eta), nu), rtol=1e-12, atol=1e-12)
    assert eta_dot(eta[0], nu[0]).shape == (6,)
    with pytest.raises(KinematicSingularityError):
        solve_jacobian(np.array([0, 0, 0, 0, -np.pi / 2, 0]), np.ones(6))
