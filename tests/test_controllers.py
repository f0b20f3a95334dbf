"""M1-M4: nominal model, designed error dynamics, predefined-time convergence, the SB3 policy protocol.

Plants: ``NOMINAL`` is a test fixture equal to the controllers' nominal model (``r_g = r_b = 0``,
``W = B``: diagonal mass matrix, no restoring forces, so ``Delta = 0``); ``bluerov2_cg0`` leaves only
the 2 N net buoyancy; the default ``bluerov2`` adds the restoring moments of its CG offset.
Closed loops run in ``ROVTrackVectorEnv`` (paper Example 1's ideal actuator, a 1e5 box that never
saturates; speed limit raised so the large initial errors do not count as divergence).
"""

from __future__ import annotations

import warnings
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest

from agents import (
    POLICIES,
    NominalModel,
    NonsingularFastTerminalSMC,
    PredefinedTimeFuzzySMC,
    PredefinedTimeNFTSMC,
    SlidingModeController,
    conservative_cv,
    make_policy,
)
from agents.base import env_parameters
from agents.m4 import joint_fuzzy_basis, joint_log_firing, normalized_basis, per_dof_fuzzy_basis
from evaluate.metrics.tracking import convergence_times
from rov_gym import ROVTrackEnv, ROVTrackVectorEnv, load_vehicle
from rov_gym.kinematics import eta_dot, jacobian, jacobian_dot_nu, ssa
from rov_gym.kinetics import restoring_forces, state_derivative
from rov_gym.spaces import OBS_DIM, build_observation, split_observation

BLUEROV2 = load_vehicle("bluerov2")
NOMINAL = BLUEROV2.replace(name="bluerov2_nominal", r_g=np.zeros(3), r_b=np.zeros(3), buoyancy=BLUEROV2.weight)
TARGET = np.array([1.0, 1.0, 6.0, 0.5, 0.5, 0.5])  # paper Example 1
DT = 1e-3


# ------------------------------------------------------------------ helpers
def random_observations(rng: np.random.Generator, n: int) -> np.ndarray:
    """Random states and references away from the singular sets (e1 = 0, e1_dot = 0, theta = ±pi/2)."""
    eta = np.concatenate([rng.uniform(-5, 5, (n, 3)), rng.uniform(-1, 1, (n, 1)), rng.uniform(-0.7, 0.7, (n, 1)),
                          rng.uniform(-3, 3, (n, 1))], axis=1)
    eta_d = eta + rng.choice([-1, 1], (n, 6)) * rng.uniform(0.05, 1.0, (n, 6))
    nu = rng.uniform(-0.5, 0.5, (n, 6))
    eta_d_dot = eta_dot(eta, nu) + rng.choice([-1, 1], (n, 6)) * rng.uniform(0.05, 0.5, (n, 6))
    eta_d_ddot = rng.uniform(-0.2, 0.2, (n, 6))
    return build_observation(eta, nu, eta_d, eta_d_dot, eta_d_ddot, np.zeros(n))


def errors_at(obs: np.ndarray, nu_dot: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """``e1``, ``e1_dot`` at time ``t + h`` along the state and reference through ``obs``.

    First-order extrapolation: its O(h^2) errors are even in ``h`` and cancel in a central difference.
    """
    p = split_observation(obs)
    eta = p["eta"] + h * eta_dot(p["eta"], p["nu"])
    nu = p["nu"] + h * nu_dot
    eta_d = p["eta_d"] + h * p["eta_d_dot"] + 0.5 * h * h * p["eta_d_ddot"]
    eta_d_dot = p["eta_d_dot"] + h * p["eta_d_ddot"]
    e1 = eta - eta_d
    e1[:, 3:] = ssa(e1[:, 3:])
    return e1, eta_dot(eta, nu) - eta_d_dot


def surface_rate_on_plant(controller, obs: np.ndarray, plant, h: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """``s`` and ``s_dot`` under the controller's wrench on ``plant``, by a central difference in time.

    Uses the plant's ``nu_dot`` (:func:`rov_gym.kinetics.state_derivative`) and the controller's
    ``surface`` only: independent of the ``J_dot nu``, ``P`` and nominal model inside the controller.
    """
    tau = controller.control_terms(obs)["tau"]
    p = split_observation(obs)
    _, nu_dot = state_derivative(p["eta"], p["nu"], tau, params=plant)
    s_plus = controller.surface(*errors_at(obs, nu_dot, h))
    s_minus = controller.surface(*errors_at(obs, nu_dot, -h))
    return controller.surface(*errors_at(obs, nu_dot, 0.0)), (s_plus - s_minus) / (2 * h)


def random_initial_states(rng: np.random.Generator, n: int, position: float = 3.0, angle: float = 1.0,
                          velocity: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Offsets from ``TARGET`` in every DOF (pitch kept below 1.1 rad) and random body velocities."""
    offset = np.concatenate([rng.uniform(-position, position, (n, 3)), rng.uniform(-angle, angle, (n, 3))], axis=1)
    offset[:, 4] *= 0.6
    return TARGET + offset, rng.uniform(-velocity, velocity, (n, 6))


def closed_loop(policies: list, vehicle, eta0: np.ndarray, nu0: np.ndarray, duration: float,
                surfaces: bool = False) -> dict[str, np.ndarray]:
    """Run ``len(policies)`` equal groups of ``ROVTrackVectorEnv`` environments, group ``g`` under ``policies[g]``.

    Returns ``e1`` ``(n, T, 6)`` (time axis -2, as :mod:`evaluate.metrics.tracking` wants), ``t`` ``(T,)`` and,
    with ``surfaces``, each group's ``s`` from its own surface.
    """
    n_group = eta0.shape[0]
    n = n_group * len(policies)
    env = ROVTrackVectorEnv(n, "paper-example-1", vehicle=vehicle, duration=duration + 1.0, max_speed=100.0)
    obs, _ = env.reset(seed=0, options={"eta0": np.tile(eta0, (len(policies), 1)),
                                        "nu0": np.tile(nu0, (len(policies), 1))})
    steps = int(round(duration / env.dt))
    e1 = np.empty((steps + 1, n, 6))
    s = np.empty((steps + 1, n, 6)) if surfaces else None
    groups = [slice(g * n_group, (g + 1) * n_group) for g in range(len(policies))]
    for k in range(steps + 1):
        p = split_observation(obs)
        e = p["eta"] - p["eta_d"]
        e[:, 3:] = ssa(e[:, 3:])
        e1[k] = e
        if surfaces:
            e_dot = eta_dot(p["eta"], p["nu"]) - p["eta_d_dot"]
            for pol, g in zip(policies, groups, strict=True):
                s[k, g] = pol.surface(e[g], e_dot[g])
        if k == steps:
            break
        action = np.concatenate([pol.predict(obs[g])[0] for pol, g in zip(policies, groups, strict=True)])
        obs, _, terminated, _, info = env.step(action)
        assert not terminated.any(), f"diverged at t = {(k + 1) * env.dt:.3f} s"
        assert not info["saturated"].any()
    out = {"e1": np.swapaxes(e1, 0, 1), "t": np.arange(steps + 1) * env.dt}
    if surfaces:
        out["s"] = np.swapaxes(s, 0, 1)
    return out


# ------------------------------------------------------------------ nominal model
def test_nominal_model_is_the_diagonal_model_without_restoring_forces(rng: np.random.Generator) -> None:
    model = NominalModel(BLUEROV2)
    np.testing.assert_array_equal(model.mass_matrix, np.diag(np.diag(BLUEROV2.mass_matrix)))
    # M_RB's parallel-axis term stays on the diagonal, the CG coupling -m S(r_g) is dropped
    assert model.mass_diagonal[3] == pytest.approx(0.16 + 11.5 * 0.02**2 + 0.12)
    assert np.count_nonzero(BLUEROV2.mass_matrix - np.diag(np.diag(BLUEROV2.mass_matrix))) > 0
    eta, nu, tau = rng.normal(0, 0.4, (50, 6)), rng.normal(0, 0.5, (50, 6)), rng.normal(0, 20, (50, 6))
    # C_o is skew-symmetric: no power
    np.testing.assert_allclose(np.einsum("ni,nij,nj->n", nu, model.coriolis_matrix(nu), nu), 0.0, atol=1e-12)
    np.testing.assert_allclose(model.damping_force(nu),
                               (BLUEROV2.linear_damping + BLUEROV2.quadratic_damping * np.abs(nu)) * nu)
    np.testing.assert_array_equal(model.restoring_force(eta), 0.0)
    # The NOMINAL fixture plant is the nominal model exactly (Delta = 0) ...
    _, nu_dot = state_derivative(eta, nu, tau, params=NOMINAL)
    np.testing.assert_allclose(NominalModel(NOMINAL).body_acceleration(eta, nu, tau), nu_dot, rtol=1e-11, atol=1e-11)
    _, nu_dot_b = state_derivative(eta, nu, tau, params=BLUEROV2)
    assert np.max(np.abs(model.body_acceleration(eta, nu, tau) - nu_dot_b)) > 1e-2  # bluerov2: Delta != 0
    # ... and bluerov2_cg0 with g(eta) added (the variant beyond the paper) is its plant exactly.
    cg0 = load_vehicle("bluerov2_cg0")
    with_g = NominalModel(cg0, include_restoring=True)
    _, nu_dot_cg0 = state_derivative(eta, nu, tau, params=cg0)
    np.testing.assert_allclose(with_g.body_acceleration(eta, nu, tau), nu_dot_cg0, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(with_g.restoring_force(eta), restoring_forces(cg0, eta))
    # computed torque inverts the forward model
    a = rng.normal(0, 1, (50, 6))
    jdn = jacobian_dot_nu(eta, nu)
    tau_a = model.wrench_for_pose_acceleration(eta, nu, a, jdn)
    eta_ddot = np.einsum("nij,nj->ni", jacobian(eta), model.body_acceleration(eta, nu, tau_a)) + jdn
    np.testing.assert_allclose(eta_ddot, a, rtol=1e-10, atol=1e-10)


# ------------------------------------------------------------------ designed error dynamics, instantaneous
def test_m1_m2_m3_surfaces_follow_their_reaching_laws_on_the_nominal_plant(rng: np.random.Generator) -> None:
    obs = random_observations(rng, 200)
    for ctrl in (SlidingModeController(NOMINAL), NonsingularFastTerminalSMC(NOMINAL), PredefinedTimeNFTSMC(NOMINAL)):
        s, s_dot = surface_rate_on_plant(ctrl, obs, NOMINAL)
        if isinstance(ctrl, SlidingModeController):
            expected = -2.0 * s - 1.5 * np.sign(s)  # -k11 s - k12 sign(s)
        elif isinstance(ctrl, NonsingularFastTerminalSMC):
            expected = -2.0 * s - 1.5 * np.sign(s)  # -k21 s - k22 sign(s)
        else:
            cv_over_tc = 0.5 * (1 / (1 * 0.1) + 1 / (1 * 0.8)) / 5.0
            expected = -cv_over_tc * (np.abs(s) ** 0.8 * np.sign(s) + np.abs(s) ** 2.6 * np.sign(s))
        np.testing.assert_allclose(s_dot, expected, rtol=1e-6, atol=1e-6, err_msg=ctrl.name)
        # ... and on bluerov2 they do not (Delta != 0): the check can fail
        _, s_dot_b = surface_rate_on_plant(ctrl, obs, BLUEROV2)
        assert np.max(np.abs(s_dot_b - expected)) > 1e-2


def test_m4_surface_rate_is_fuzzy_error_minus_reaching_control_on_the_nominal_plant(rng: np.random.Generator) -> None:
    """``s_dot = Wtilde^T Psi - tau_r`` with, on the nominal plant, ``W^T Psi = Q`` (Delta = 0)."""
    obs = random_observations(rng, 200)
    for kw in ({}, {"rules": "per_dof", "tcs": 3.0, "tcr": 7.0}, {"sigma21_variant": "printed"}):
        m4 = PredefinedTimeFuzzySMC(NOMINAL, **kw)
        m4.weights = rng.normal(0, 0.5, (200, m4.n_rules, 6))
        s, s_dot = surface_rate_on_plant(m4, obs, NOMINAL)
        t = m4.tracking_errors(obs)
        e1, e1_dot = t["e1"], t["e1_dot"]
        # Lemma 1 / eq. 19 / eq. 27c written out here from docs/model.md#lemma-1, not taken from the controller
        ell = 1.0 / (0.2 * np.sqrt(3.0))
        sigma2x = 6.0 ** (0.1 if m4.sigma21_variant == "proof" else -0.1)
        q_term = np.pi * ell / m4.tcs * 0.8 * np.abs(e1) ** -0.2 * e1_dot
        tau_r = (np.pi * ell / m4.tcr * (s + sigma2x * np.abs(s) ** 1.2 * np.sign(s) + np.abs(s) ** 0.8 * np.sign(s))
                 + 1e-3 * np.sign(s))
        estimate = np.einsum("nki,nki->ni", m4.weights, m4.fuzzy_basis(e1, e1_dot))
        np.testing.assert_allclose(s_dot, q_term - estimate - tau_r, rtol=1e-6, atol=1e-6)


def test_designed_reaching_laws_in_closed_loop() -> None:
    """M1, M2 and M3 in ROVTrackVectorEnv on the nominal plant: ``s(t)`` follows the designed ODE."""
    rng = np.random.default_rng(3)
    eta0, nu0 = random_initial_states(rng, 6, position=1.0, angle=0.5, velocity=0.5)
    m1, m2, m3 = SlidingModeController(NOMINAL), NonsingularFastTerminalSMC(NOMINAL), PredefinedTimeNFTSMC(NOMINAL)
    for c in (m1, m2, m3):
        c.action_scale = np.full(6, 1e5)
    run = closed_loop([m1, m2, m3], NOMINAL, eta0, nu0, duration=0.8, surfaces=True)
    t, s = run["t"], run["s"]
    n = eta0.shape[0]

    # M1, M2: s_dot = -k s - k' sign(s): |s| = (|s0| + k'/k) e^{-k t} - k'/k until it reaches 0
    for g in (0, 1):
        s_g = s[g * n:(g + 1) * n]
        s0 = s_g[:, :1, :]
        exact = np.sign(s0) * np.maximum((np.abs(s0) + 0.75) * np.exp(-2.0 * t[None, :, None]) - 0.75, 0.0)
        np.testing.assert_allclose(s_g, exact, atol=5e-3 + 5e-3 * np.abs(s0).max(), err_msg=f"M{g + 1}")
    # M3: integrate its reaching law finely from s0 and compare
    s_g = s[2 * n:]
    ref = s_g[:, 0, :].copy()
    exact = [ref.copy()]
    h = DT / 10
    for _ in range(len(t) - 1):
        for _ in range(10):
            k1 = -m3.reaching_law(ref)
            k2 = -m3.reaching_law(ref + 0.5 * h * k1)
            k3 = -m3.reaching_law(ref + 0.5 * h * k2)
            k4 = -m3.reaching_law(ref + h * k3)
            ref = ref + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        exact.append(ref.copy())
    np.testing.assert_allclose(s_g, np.swapaxes(np.array(exact), 0, 1), atol=5e-3 + 5e-3 * np.abs(s_g[:, 0]).max(),
                               err_msg="M3")


def test_m3_conservative_cv_bounds_the_reaching_time_by_tc() -> None:
    m3 = PredefinedTimeNFTSMC(tc=5.0)
    np.testing.assert_allclose(m3.cv, 5.625)
    np.testing.assert_allclose(conservative_cv(1.0, 1.0, 0.9, 1.8), 5.625)
    assert m3.reaching_time_bound() == pytest.approx(5.0)
    # V = s^2 from 1e-6 .. 1e3 reaches 0 before Tc (fixed-step RK4 on s, vectorised; beyond 1e3 the
    # sig(s)^2.6 term needs a smaller step)
    s = np.sqrt(np.logspace(-6, 3, 30))[:, None] * np.ones(6)
    dt, t_hit = 1e-3, np.full(s.shape, np.inf)
    for k in range(1, 5001):
        k1 = -m3.reaching_law(s)
        k2 = -m3.reaching_law(s + 0.5 * dt * k1)
        k3 = -m3.reaching_law(s + 0.5 * dt * k2)
        k4 = -m3.reaching_law(s + dt * k3)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t_hit = np.where((np.abs(s) < 1e-9) & ~np.isfinite(t_hit), k * dt, t_hit)
    assert np.all(t_hit <= 5.0) and t_hit.max() > 1.0


# ------------------------------------------------------------------ M4 predefined-time convergence
@pytest.fixture(scope="module")
def m4_initial_states() -> tuple[np.ndarray, np.ndarray]:
    return random_initial_states(np.random.default_rng(2025), 12)


@pytest.fixture(scope="module")
def m4_nominal_runs(m4_initial_states) -> dict[str, np.ndarray]:
    """The paper's M4 (first 12 envs) and M4 with frozen weights (gamma = 0, last 12) on the nominal plant."""
    eta0, nu0 = m4_initial_states
    env_probe = ROVTrackEnv("paper-example-1")
    adaptive = make_policy("M4", env_probe, vehicle=BLUEROV2)  # the controllers' model: bluerov2's nominal model
    frozen = make_policy("M4", env_probe, vehicle=BLUEROV2, gamma=0.0)
    bound = adaptive.settling_time_bound()
    assert bound == pytest.approx(20.0 / 3.0)
    return {**closed_loop([adaptive, frozen], NOMINAL, eta0, nu0, duration=bound + 0.3), "bound": bound}


def assert_settled_before(run: dict[str, np.ndarray], bound: float) -> None:
    first, settled = convergence_times(run["e1"], run["t"])  # band |e| <= max(0.02 |e0|, 1e-3), docs/model.md#metrics
    assert np.all(np.isfinite(settled)), "some DOF never settled in the band"
    assert settled.max() <= bound, f"settling times per DOF {np.nanmax(settled, axis=0)} exceed {bound:.3f} s"
    assert np.all(first <= settled)


def test_m4_reaches_the_band_before_the_bound_on_the_nominal_plant(m4_nominal_runs, m4_initial_states) -> None:
    """Ideal unsaturated actuator, random initial states in every DOF (Delta = 0): settled before T*(Tcs) + T*(Tcr)."""
    n = m4_initial_states[0].shape[0]
    run = m4_nominal_runs
    assert_settled_before({"e1": run["e1"][:n], "t": run["t"]}, run["bound"])


@pytest.fixture(scope="module")
def m4_cg0_run(m4_initial_states) -> dict[str, np.ndarray]:
    eta0, nu0 = m4_initial_states
    m4 = make_policy("M4", ROVTrackEnv("paper-example-1"), vehicle=BLUEROV2)
    bound = m4.settling_time_bound()
    return {**closed_loop([m4], "bluerov2_cg0", eta0, nu0, duration=bound + 0.3), "bound": bound}


def test_m4_reaches_the_band_before_the_bound_on_bluerov2_cg0(m4_cg0_run) -> None:
    """As on the nominal plant, with the 2 N net buoyancy of bluerov2_cg0 as the only uncertainty."""
    assert_settled_before(m4_cg0_run, m4_cg0_run["bound"])


def test_m4_errors_vanish_without_adaptation_but_not_with_it(m4_nominal_runs, m4_initial_states) -> None:
    """Pinned on the nominal plant: with gamma = 0 the errors go to ~0 before the bound; the paper's
    gamma = 1.6 winds the fuzzy weights up in the reaching phase and leaves a slow tail (measured
    max |e| / |e0| 0.54 % at the bound against 5e-10 m with gamma = 0), still inside the 2 % band."""
    n = m4_initial_states[0].shape[0]
    run = m4_nominal_runs
    k = np.searchsorted(run["t"], run["bound"])
    e0 = np.abs(run["e1"][:, 0, :])
    e_bound = np.abs(run["e1"][:, k, :])
    assert e_bound[n:].max() < 1e-7
    relative_tail = (e_bound[:n] / np.maximum(e0[:n], 0.05)).max()
    assert 1e-3 < relative_tail < 2e-2, relative_tail


def test_m4_rotational_errors_are_slower_on_bluerov2(m4_initial_states, m4_cg0_run) -> None:
    """The CG offset's restoring moments are not in the nominal model: the fuzzy system has to learn
    them, and Theorem 3's premise (approximation error below chi) does not hold meanwhile. Pinned
    (measured, same 12 initial states): translation settles by 1.4 s; 5 of the 36 rotational
    (episode, DOF) pairs settle before the bound, most not within 8.5 s; at the bound the rotational
    errors are 0.013-0.029 rad against ~0.001 rad on bluerov2_cg0, and they keep decaying (x 0.60-0.66
    from the bound to 8.5 s)."""
    eta0, nu0 = m4_initial_states
    m4 = PredefinedTimeFuzzySMC(BLUEROV2, action_scale=np.full(6, 1e5))
    bound = m4.settling_time_bound()
    run = closed_loop([m4], "bluerov2", eta0, nu0, duration=8.5)
    t = run["t"]
    _, settled = convergence_times(run["e1"], t)
    assert np.all(settled[:, :3] <= bound)
    rotational = np.where(np.isnan(settled[:, 3:]), np.inf, settled[:, 3:])  # NaN: not settled by 8.5 s
    assert np.median(rotational) > bound
    k_bound = np.searchsorted(t, bound)
    rot_bound = np.abs(run["e1"][:, k_bound, 3:]).max(axis=0)
    rot_bound_cg0 = np.abs(m4_cg0_run["e1"][:, np.searchsorted(m4_cg0_run["t"], bound), 3:]).max(axis=0)
    assert np.all(rot_bound > 8e-3) and np.all(rot_bound < 5e-2), rot_bound
    assert np.all(rot_bound > 5 * rot_bound_cg0), (rot_bound, rot_bound_cg0)
    rot_end = np.abs(run["e1"][:, -1, 3:]).max(axis=0)
    assert np.all(rot_end < 0.75 * rot_bound), (rot_end, rot_bound)


# ------------------------------------------------------------------ fuzzy basis
def test_fuzzy_basis_log_domain_matches_the_plain_product(rng: np.random.Generator) -> None:
    c, w = np.array([-np.pi / 6, -np.pi / 12, 0.0, np.pi / 12, np.pi / 6]), np.pi / 24
    x = rng.uniform(-0.3, 0.3, (40, 12))
    mu = np.exp(-(((x[:, :, None] - c) / w) ** 2))  # (n, 12, 5)
    plain = mu.prod(axis=1) / mu.prod(axis=1).sum(axis=1, keepdims=True)
    np.testing.assert_allclose(joint_fuzzy_basis(x, c, w).T, plain, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(joint_fuzzy_basis(x, c, w), normalized_basis(joint_log_firing(x, c, w)), atol=1e-13)
    # errors of metres: the plain product underflows to 0/0, the log-domain basis does not
    big = rng.uniform(-5, 5, (40, 12))
    with np.errstate(all="ignore"):
        mu_big = np.exp(-(((big[:, :, None] - c) / w) ** 2)).prod(axis=1)
        assert np.any(mu_big.sum(axis=1) == 0.0)
    psi = joint_fuzzy_basis(big * 100, c, w)
    assert np.all(np.isfinite(psi)) and np.allclose(psi.sum(axis=0), 1.0)
    # per-DOF grid: 25 rules on (e1_i, e1_dot_i), equal to the plain product over the grid
    e1, e1d = rng.uniform(-0.3, 0.3, (7, 6)), rng.uniform(-0.3, 0.3, (7, 6))
    pd = per_dof_fuzzy_basis(e1, e1d, c, w)  # (25, n, 6)
    me = np.exp(-(((e1[..., None] - c) / w) ** 2))
    md = np.exp(-(((e1d[..., None] - c) / w) ** 2))
    grid = (me[..., :, None] * md[..., None, :]).reshape(7, 6, 25)
    np.testing.assert_allclose(np.moveaxis(pd, 0, -1), grid / grid.sum(-1, keepdims=True), rtol=1e-9, atol=1e-14)
    m4 = PredefinedTimeFuzzySMC(rules="per_dof")
    assert m4.n_rules == 25 and m4.fuzzy_basis(e1, e1d).shape == (7, 25, 6)
    assert PredefinedTimeFuzzySMC().fuzzy_basis(e1, e1d).shape == (7, 5, 6)


def test_m4_adaptive_law_is_forward_euler_per_environment(rng: np.random.Generator) -> None:
    obs = random_observations(rng, 5)
    # the reference's equations (the compiled backend equals them to rounding: test_compiled_controllers.py)
    m4 = PredefinedTimeFuzzySMC(dt=0.01, gamma=[1, 2, 3, 4, 5, 6], backend="numpy")
    m4.weights = rng.normal(0, 0.1, (5, 5, 6))
    before = m4.weights
    terms = m4.control_terms(obs)
    tau = m4.compute_wrench(obs)
    np.testing.assert_array_equal(tau, terms["tau"])  # the wrench uses the weights before the update
    expected = before + 0.01 * np.arange(1, 7) * terms["s"][:, None, :] * terms["psi"]
    np.testing.assert_allclose(m4.weights, expected, rtol=1e-14)


def test_boundary_layer_switching() -> None:
    m4 = PredefinedTimeFuzzySMC(switching="boundary_layer", boundary_width=0.1, chi=0.3, phibar=0.2)
    sign = PredefinedTimeFuzzySMC(chi=0.3, phibar=0.2)
    s = np.array([[-1.0, -0.05, 0.0, 0.02, 0.1, 2.0]])
    np.testing.assert_allclose(m4.reaching_control(s) - sign.reaching_control(s),
                               0.5 * (np.clip(s / 0.1, -1, 1) - np.sign(s)), atol=1e-15)
    m1 = SlidingModeController(switching="boundary_layer", boundary_width=0.5)
    np.testing.assert_allclose(m1.reaching_law(s), 2 * s + 1.5 * np.clip(s / 0.5, -1, 1))


# ------------------------------------------------------------------ parameters
@pytest.mark.parametrize(
    ("name", "kwargs", "match"),
    [
        ("M1", {"k10": 0.0}, "k10"), ("M1", {"k11": -1.0}, "k11"), ("M1", {"k12": -0.1}, "k12"),
        ("M1", {"switching": "tanh"}, "switching"), ("M1", {"boundary_width": 0.0}, "boundary_width"),
        ("M1", {"k10": [1, 2, 3]}, "k10"), ("M1", {"dt": 0.0}, "dt"), ("M1", {"action_scale": [1, 1, 1, 1, 1, 0]},
                                                                     "action_scale"),
        ("M2", {"q21": 1.5}, "q21"), ("M2", {"q21": 0.0}, "q21"), ("M2", {"p21": 0.5}, "p21"),
        ("M2", {"w2": 0.0}, "w2"), ("M2", {"b2": -3.0}, "b2"), ("M2", {"k21": 0.0}, "k21"),
        ("M3", {"p32": 1.2}, "p32"), ("M3", {"p32": 0.3}, "p32"), ("M3", {"q32": 0.9}, "q32"),
        ("M3", {"k31": 0.0}, "k31"), ("M3", {"tc": 0.0}, "tc"), ("M3", {"q31": 2.0}, "q31"),
        ("M4", {"alpha": 1.0}, "alpha"), ("M4", {"alpha": 0.0}, "alpha"), ("M4", {"sigma1": 2.0}, "sigma1"),
        ("M4", {"sigma2": 0.0}, "sigma2"), ("M4", {"sigma3": -1.0}, "sigma3"), ("M4", {"tc": -1.0}, "tc"),
        ("M4", {"tcs": 0.0}, "tcs"), ("M4", {"gamma": -1.6}, "gamma"), ("M4", {"chi": -1e-3}, "chi"),
        ("M4", {"phibar": float("nan")}, "phibar"), ("M4", {"rules": "grid"}, "rules"),
        ("M4", {"sigma21_variant": "paper"}, "sigma21_variant"), ("M4", {"width": 0.0}, "width"),
        ("M4", {"centres": [0.0]}, "centres"),
    ],
)
def test_invalid_parameters_raise_errors_that_name_them(name: str, kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make_policy(name, **kwargs)


def test_registry_and_make_policy() -> None:
    assert set(POLICIES) == {"M1", "M2", "M3", "M4"}
    assert isinstance(make_policy("m4"), PredefinedTimeFuzzySMC)
    with pytest.raises(ValueError, match=r"unknown policy 'M5'.*\['M1', 'M2', 'M3', 'M4', 'M4\+residual'"):
        make_policy("M5")
    m4 = make_policy("M4", gamma=2.0, tcs=3.0)
    assert m4.tcs == 3.0 and m4.tcr == 5.0 and np.all(m4.gamma == 2.0)
    assert m4.config()["gamma"] == [2.0] * 6


# ------------------------------------------------------------------ the policy protocol
def test_from_env_reads_every_kind_of_environment() -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rov_gym.sb3 import ROVTrackVecEnv

    single = ROVTrackEnv("paper-example-2", dt=0.002, tc=7.0)
    expected = env_parameters(single)
    assert expected["dt"] == 0.002 and expected["tc"] == 7.0 and expected["vehicle"].name == "bluerov2"
    envs = {
        "gym.make": gym.make("ROVTrack-v0", scenario="paper-example-2", dt=0.002, tc=7.0),
        "vector": ROVTrackVectorEnv(3, "paper-example-2", dt=0.002, tc=7.0),
        "sb3 adapter": ROVTrackVecEnv(3, scenario="paper-example-2", dt=0.002, tc=7.0),
        "DummyVecEnv": DummyVecEnv([lambda: ROVTrackEnv("paper-example-2", dt=0.002, tc=7.0)] * 2),
    }
    for label, env in envs.items():
        m4 = PredefinedTimeFuzzySMC.from_env(env)
        assert (m4.dt, m4.tc, m4.tcs, m4.tcr) == (0.002, 7.0, 7.0, 7.0), label
        np.testing.assert_array_equal(m4.action_scale, single.action_scale, err_msg=label)
        assert m4.vehicle.as_dict() == single.vehicle.as_dict(), label
    m3 = make_policy("M3", envs["vector"], tc=4.0)  # overrides win
    assert m3.tc == 4.0
    with pytest.raises(ValueError, match="action_scale"):
        make_policy("M1", SimpleNamespace(vehicle=BLUEROV2, dt=0.001, tc=5.0))


@pytest.mark.filterwarnings("ignore:.*batch size changed:RuntimeWarning")
def test_predict_shapes_dtypes_and_clipping(rng: np.random.Generator) -> None:
    env = ROVTrackEnv("paper-example-2")
    obs = random_observations(rng, 5)
    for name in POLICIES:
        pol = make_policy(name, env)
        a, state = pol.predict(obs[0])
        assert a.shape == (6,) and a.dtype == np.float32 and state is None
        a, _ = pol.predict(obs, state=None, episode_start=np.ones(5, bool), deterministic=True)
        assert a.shape == (5, 6) and a.dtype == np.float32 and np.all(np.abs(a) <= 1.0)
        a32, _ = pol.predict(obs.astype(np.float32))
        assert a32.shape == (5, 6)
        far = obs.copy()
        far[:, 12:15] += 40.0  # 40 m away: the request is clipped to the actuator's reach
        a, _ = pol.predict(far)
        assert np.all(np.abs(a) <= 1.0) and np.any(np.abs(a) == 1.0)
        tau = pol.compute_wrench(obs[0])
        assert tau.shape == (1, 6) and tau.dtype == np.float64
        with pytest.raises(ValueError, match="observation"):
            pol.predict(np.zeros(30))
        with pytest.raises(ValueError, match="episode_start"):
            pol.predict(obs, episode_start=np.ones(3, bool))
    with pytest.raises(ValueError, match="action_scale"):
        PredefinedTimeFuzzySMC().predict(obs)
    assert OBS_DIM == 31


def test_episode_start_resets_only_the_flagged_environments(rng: np.random.Generator) -> None:
    obs = random_observations(rng, 4)
    m4 = PredefinedTimeFuzzySMC(action_scale=np.ones(6))
    for _ in range(3):
        m4.predict(obs)
    w = m4.weights
    assert w.shape == (4, 5, 6) and np.all(np.any(w != 0, axis=(1, 2)))
    start = np.array([False, True, False, True])
    m4.predict(obs, episode_start=start)
    terms = m4.control_terms(obs)  # the weights after the call: one Euler step from 0 for envs 1, 3
    w_after = m4.weights
    np.testing.assert_allclose(w_after[start], (m4.dt * m4.gamma * terms["s"][:, None, :] * terms["psi"])[start],
                               rtol=1e-12)
    step = m4.dt * m4.gamma * terms["s"][:, None, :] * terms["psi"]
    np.testing.assert_allclose(w_after[~start], w[~start] + step[~start], rtol=1e-6)
    m4.reset()
    assert not np.any(m4.weights)
    # a new batch size re-allocates (with a warning when weights are discarded)
    m4.predict(obs)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        m4.predict(obs[:2])
    assert m4.weights.shape == (2, 5, 6) and any("batch size" in str(c.message) for c in caught)


def test_evaluate_policy_matches_a_hand_written_loop() -> None:
    """SB3's evaluate_policy runs M4 on a DummyVecEnv of 4 envs and on the native vector env alike."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    from rov_gym.sb3 import ROVTrackVecEnv

    kw = {"scenario": "paper-example-2", "duration": 0.25}

    # hand-written loop: one env, one fresh controller per episode
    env = ROVTrackEnv(**kw)
    obs, _ = env.reset(seed=0)
    m4 = make_policy("M4", env)
    ret, done, first = 0.0, False, True
    while not done:
        a, _ = m4.predict(obs, episode_start=np.array([first]))
        first = False
        obs, r, term, trunc, _ = env.step(a)
        ret += r
        done = term or trunc

    dummy = DummyVecEnv([lambda: Monitor(ROVTrackEnv(**kw))] * 4)
    native = VecMonitor(ROVTrackVecEnv(4, **kw))
    for label, venv in (("DummyVecEnv", dummy), ("native", native)):
        pol = make_policy("M4", venv)
        returns, lengths = evaluate_policy(pol, venv, n_eval_episodes=8, return_episode_rewards=True)
        assert len(returns) == 8 and all(n == 250 for n in lengths), label
        # 2 episodes per env: the second equals the first only if episode_start reset the weights
        np.testing.assert_allclose(returns, ret, rtol=1e-6, err_msg=label)


def test_m4_leakage_variant_decays_weights_and_defaults_to_the_paper() -> None:
    """leakage = 0 is the paper's law exactly; leakage > 0 shrinks the weights where s Psi = 0."""
    from agents import make_policy

    env = ROVTrackEnv("paper-example-2")
    obs, _ = env.reset(seed=0)
    paper, leaky0, leaky = (make_policy("M4", env), make_policy("M4", env, leakage=0.0),
                            make_policy("M4", env, leakage=5.0))
    for p in (paper, leaky0, leaky):
        for _ in range(50):
            p.predict(obs)
    np.testing.assert_array_equal(paper.weights, leaky0.weights)
    assert np.abs(leaky.weights).sum() < np.abs(paper.weights).sum()
    # exactly on the reference (t = 0 of the helix: eta = eta_d = 0, so J = I and nu = eta_d_dot gives s = 0),
    # the leaky weights decay by (1 - dt gamma leakage) per step
    on_ref = obs.copy()
    on_ref[:6] = on_ref[12:18]
    on_ref[6:12] = on_ref[18:24]
    np.testing.assert_allclose(leaky.control_terms(on_ref)["s"], 0.0, atol=1e-15)
    w = leaky.weights.copy()
    leaky.predict(on_ref)
    np.testing.assert_allclose(leaky.weights, w * (1 - env.dt * 1.6 * 5.0), rtol=1e-12)
    with pytest.raises(ValueError, match="leakage"):
        make_policy("M4", env, leakage=-1.0)
