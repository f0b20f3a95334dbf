"""Ocean models (docs/ocean.md): Gauss-Markov current statistics, depth profile, Galilean invariance, waves, faults."""

from __future__ import annotations

import numpy as np
import pytest

from rov_gym import _kernels
from rov_gym import _ocean_kernels as ok
from rov_gym.ocean import (
    GRAVITY,
    CurrentModel,
    OceanConditions,
    ThrusterFault,
    WaveModel,
    depth_factor,
    draw_wave_components,
    gauss_markov_coefficients,
    gauss_markov_step,
    orbital_kinematics,
    surface_elevation,
    wave_spectrum,
)
from rov_gym.ocean_sim import OceanRuntime
from rov_gym.scenarios import Scenario, get_scenario
from rov_gym.simulator import BatchSimulator

N_ACT = 8


def _runtime(cond: OceanConditions, n: int, dt: float, seed: int = 0) -> tuple[OceanRuntime, dict]:
    rt = OceanRuntime(cond, n, dt, N_ACT, _kernels.INFO_SIZE)
    rngs = [np.random.default_rng(seed + i) for i in range(n)]
    arrays = {"state": np.zeros((n, 12)), "faults": _kernels.healthy_faults(n, N_ACT),
              "info": np.zeros((n, rt.info_end)), "fluid": np.zeros((n, 6)), "base": np.zeros((n, 3)),
              "u": np.zeros((n, N_ACT)), "active": np.ones(n, dtype=bool), "step": np.zeros(n, dtype=np.int64)}
    rt.reset(np.arange(n), rngs, arrays["state"], arrays["faults"], arrays["info"])
    return rt, arrays


def _advance(rt: OceanRuntime, a: dict) -> None:
    rt.fluid_stage(a["active"], a["step"], a["state"], a["base"], a["fluid"], a["faults"], a["u"], a["info"])
    a["step"] += 1


# ------------------------------------------------------------------ random numbers
def test_the_compiled_normal_generator_is_standard_normal():
    """The ziggurat's draws: moments, Kolmogorov-Smirnov, 40 bins (chi-square) and the tail beyond the base strip
    (its own code path) against the standard normal, on 10^6 draws of one stream."""
    from scipy import stats

    x = ok.draw_normals(np.array([2026], dtype=np.uint64), 0, 1_000_000)
    n = x.size
    assert abs(x.mean()) < 4 / np.sqrt(n)
    assert x.var() == pytest.approx(1.0, abs=4 * np.sqrt(2 / n))
    assert abs(stats.kurtosis(x)) < 4 * np.sqrt(24 / n)
    assert stats.kstest(x, "norm").pvalue > 1e-3
    edges = np.r_[-np.inf, np.linspace(-3, 3, 39), np.inf]
    expected = n * np.diff(stats.norm.cdf(edges))
    assert stats.chisquare(np.histogram(x, edges)[0], expected).pvalue > 1e-3
    p_tail = 2 * stats.norm.sf(ok._ZIG_R)
    assert abs(np.sum(np.abs(x) > ok._ZIG_R) - n * p_tail) < 5 * np.sqrt(n * p_tail)
    assert np.sum(x > ok._ZIG_R) > 0 and np.sum(x < -ok._ZIG_R) > 0


# ------------------------------------------------------------------ current
def _speed_series(model: CurrentModel, dt: float, n_env: int, n_steps: int) -> np.ndarray:
    rt, a = _runtime(OceanConditions(current=model), n_env, dt)
    out = np.empty((n_steps, n_env))
    for k in range(n_steps):
        out[k] = rt.cur_x[:, 0]
        _advance(rt, a)
    return out


@pytest.mark.parametrize("dt", [0.05, 1.0])
def test_gauss_markov_stationary_mean_variance_and_correlation_time(dt):
    """Mean, variance sigma^2/(2 mu) and correlation exp(-lag/tau) over 2000 environments, for two steps."""
    tau, std, mean = 20.0, 0.05, 1.0
    model = CurrentModel(speed_mean=mean, speed_std=std, speed_tau=tau, speed_min=0.0, speed_max=10.0)
    lag = int(round(tau / dt))
    x = _speed_series(model, dt, 2000, lag + 1)
    assert abs(x[0].mean() - mean) < 4 * std / np.sqrt(2000)
    assert x[-1].var() == pytest.approx(std**2, rel=0.1)
    corr = np.corrcoef(x[0], x[-1])[0, 1]
    assert corr == pytest.approx(np.exp(-1.0), abs=0.05)


def test_gauss_markov_coefficients_are_the_exact_discretisation():
    """a = exp(-mu h), b = sigma sqrt((1 - exp(-2 mu h)) / (2 mu)) with sigma = std sqrt(2 mu)."""
    tau, std, h = 30.0, 0.1, 0.7
    mu, sigma = 1 / tau, std * np.sqrt(2 / tau)
    a, b = gauss_markov_coefficients(tau, std, h)
    assert a == pytest.approx(np.exp(-mu * h))
    assert b == pytest.approx(sigma * np.sqrt((1 - np.exp(-2 * mu * h)) / (2 * mu)))


def test_gauss_markov_saturates_at_its_bounds():
    model = CurrentModel(speed_mean=0.2, speed_std=0.3, speed_tau=5.0, speed_min=0.1, speed_max=0.3,
                         heading=0.0, heading_std=1.0, heading_max_deviation=0.2, vertical_std=0.5,
                         vertical_max=0.05)
    rt, a = _runtime(OceanConditions(current=model), 200, 0.5)
    seen = []
    for _ in range(100):
        _advance(rt, a)
        seen.append(rt.cur_x.copy())
    seen = np.array(seen)
    assert seen[..., 0].min() >= 0.1 and seen[..., 0].max() <= 0.3
    assert np.abs(seen[..., 1]).max() <= 0.05 and np.abs(seen[..., 2]).max() <= 0.2
    assert (seen[..., 0] == 0.3).any() and (seen[..., 0] == 0.1).any()  # the bounds are reached, not avoided
    # the compiled step equals the reference formula for given noise draws
    x = np.array([0.2, 0.29, 0.11])
    assert np.all(gauss_markov_step(x, 0.2, 0.9, 0.5, np.array([0.0, 1.0, -1.0]), 0.1, 0.3) == [0.2, 0.3, 0.1])


@pytest.mark.parametrize("profile", ["uniform", "linear", "power"])
def test_current_depth_profile(profile):
    """The NED current at depth z is V f(z) [cos a cos b, sin b, sin a cos b]; f from rov_gym.ocean.depth_factor."""
    model = CurrentModel(speed_std=0.0, heading=0.5, heading_std=0.0, vertical_std=0.0, profile=profile)
    cond = OceanConditions(current=model, water_depth=20.0)
    rt, a = _runtime(cond, 5, 0.1)
    z = np.array([0.0, 5.0, 10.0, 19.0, 25.0])
    a["state"][:, 2] = z
    _advance(rt, a)
    f = depth_factor(z, profile, 20.0, 1 / 7)
    expected = 0.2 * f[:, None] * np.array([np.cos(0.5), np.sin(0.5), 0.0])
    assert np.allclose(a["fluid"][:, :3], expected, atol=1e-15)
    if profile == "power":
        assert f[2] == pytest.approx(0.5 ** (1 / 7)) and f[4] == 0.0


def _coasting_run(current: tuple[float, float, float], nu0: np.ndarray, seconds: float = 5.0) -> np.ndarray:
    sc = Scenario(name="galilean", actuator="ideal", wrench_limit=(50.0,) * 6, trajectory="setpoint",
                  trajectory_kwargs={"target": (0.0,) * 6}, eta0=(0.5, -0.3, 2.0, 0.2, -0.1, 0.7), nu0=tuple(nu0),
                  duration=seconds, dt=0.01, current_ned=current)
    sim = BatchSimulator(sc, 1)
    sim.reset_envs(np.array([0]), [np.random.default_rng(0)])
    action = np.array([[0.1, -0.2, 0.05, 0.02, 0.0, -0.03]])
    out = []
    for _ in range(sim.n_steps):
        sim.advance(action)
        out.append(np.concatenate([[sim.time[0]], sim.state[0, :12]]))
    return np.array(out)


def test_galilean_invariance_of_a_uniform_constant_current():
    """In a uniform constant current c, the motion from nu0 + [R^T c; 0] is the still-water motion from nu0
    carried along by c: eta(t) = eta_still(t) + [c t; 0]. Fails if the current-rotation term M_A nu_c_dot
    (``_kernels._current_rotation_force``) has the wrong sign: 1.8 m over these 5 s (checked by that edit)."""
    from rov_gym.kinematics import rotation_matrix

    c = np.array([0.3, -0.2, 0.1])
    nu0 = np.array([0.2, 0.1, -0.05, 0.1, -0.2, 0.3])
    R0 = rotation_matrix(0.2, -0.1, 0.7)
    moving = _coasting_run(tuple(c), nu0 + np.concatenate([R0.T @ c, np.zeros(3)]))
    still = _coasting_run((0.0, 0.0, 0.0), nu0)
    t = moving[:, 0]
    # exact in continuous time; RK4 at 10 ms leaves ~1e-8 m over 5 s (a flipped current term: 1.8 m)
    assert np.max(np.abs(moving[:, 1:4] - c * t[:, None] - still[:, 1:4])) < 1e-7
    assert np.max(np.abs(moving[:, 4:7] - still[:, 4:7])) < 1e-7
    assert np.max(np.abs(moving[:, 10:13] - still[:, 10:13])) < 1e-7
    rel = [moving[k, 7:10] - rotation_matrix(*moving[k, 4:7]).T @ c for k in range(len(t))]
    assert np.max(np.abs(np.array(rel) - still[:, 7:10])) < 1e-7


# ------------------------------------------------------------------ waves
def test_wave_spectrum_integrates_to_hs_squared_over_16():
    w = np.linspace(0.01, 30.0, 400_000)
    for gamma in (1.0, 3.3):
        s = wave_spectrum(w, 1.5, 8.0, gamma)
        assert np.trapezoid(s, w) == pytest.approx(1.5**2 / 16, rel=1e-3)
        assert w[np.argmax(s)] == pytest.approx(2 * np.pi / 8.0, rel=0.01)


@pytest.mark.parametrize("spectrum", ["jonswap", "pierson-moskowitz"])
def test_realised_surface_elevation_zeroth_moment(spectrum):
    """The variance of the realised elevation (long record, 40 seeds) is Hs^2/16 within 5 %."""
    model = WaveModel(hs=1.2, tp=7.0, spectrum=spectrum, n_components=32)
    t = np.arange(0.0, 3000.0, 0.25)
    m0 = [surface_elevation(draw_wave_components(model, np.random.default_rng(s)), 3.0, -2.0, t).var()
          for s in range(40)]
    assert np.mean(m0) == pytest.approx(1.2**2 / 16, rel=0.05)


def test_wave_dispersion_and_depth_decay():
    comps = draw_wave_components(WaveModel(n_components=12), np.random.default_rng(1))
    a, w, k = comps[:, 0], comps[:, 1], comps[:, 2]
    assert np.allclose(w**2, GRAVITY * k)  # deep water
    one = comps[:1]
    speeds = [np.linalg.norm(orbital_kinematics(one, 1.0, 2.0, z, 3.3)[0]) for z in (0.0, 2.0, 10.0)]
    assert np.allclose(speeds, w[0] * a[0] * np.exp(-k[0] * np.array([0.0, 2.0, 10.0])))


def test_compiled_orbital_kinematics_equal_the_reference():
    model = WaveModel(n_components=10, spreading=4.0)
    rng = np.random.default_rng(3)
    comps = [draw_wave_components(model, rng) for _ in range(4)]
    packed = np.stack([np.stack([c[:, 0], c[:, 1], c[:, 2], c[:, 2] * np.cos(c[:, 3]), c[:, 2] * np.sin(c[:, 3]),
                                 np.cos(c[:, 3]), np.sin(c[:, 3]), c[:, 4]], axis=1) for c in comps])
    pos = rng.uniform(-5, 5, (4, 3))
    pos[:, 2] = [0.0, 1.0, 4.0, -1.0]
    out = np.empty((4, 6))
    ok.orbital_rows(packed, pos, 12.5, out)
    for i in range(4):
        v, acc = orbital_kinematics(comps[i], *pos[i], 12.5)
        assert np.allclose(out[i], np.concatenate([v, acc]), atol=1e-12)
    # the acceleration is the time derivative of the velocity
    h = 1e-5
    v1, _ = orbital_kinematics(comps[0], *pos[0], 12.5 + h)
    v0, _ = orbital_kinematics(comps[0], *pos[0], 12.5 - h)
    assert np.allclose((v1 - v0) / (2 * h), out[0, 3:], atol=1e-6)


def test_waves_enter_as_fluid_velocity_and_acceleration():
    cond = OceanConditions(waves=WaveModel(hs=1.0, update_period=0.01))
    rt, a = _runtime(cond, 3, 0.01)
    a["state"][:, 2] = 1.0
    _advance(rt, a)
    for i in range(3):
        comps = rt.waves[i]
        ref = np.empty((1, 6))
        ok.orbital_rows(comps[None], a["state"][i:i + 1, :3], 0.0, ref)
        assert np.allclose(a["fluid"][i, 3:], ref[0, 3:])
        assert np.allclose(a["fluid"][i, :3], ref[0, :3] + 0.005 * ref[0, 3:])  # first-order hold to mid-period
    assert np.abs(a["fluid"]).max() > 0


def test_fluid_acceleration_force_is_froude_krylov_plus_added_mass():
    """nu_dot in a uniformly accelerating fluid (at rest, level, zero wrench) = M^-1 (rho V + M_A) a_f."""
    from rov_gym.kinetics import pack_params
    from rov_gym.params import load_vehicle

    v = load_vehicle("bluerov2")
    prm = pack_params(v)[None]
    state = np.zeros((1, 12))
    fluid = np.zeros((1, 6))
    fluid[0, 3:] = [0.3, -0.2, 0.1]
    out = np.empty((1, 12))
    _kernels.derivative_batch(state, np.zeros((1, 6)), prm, fluid, np.eye(6), np.zeros((0, 0)), np.zeros(0),
                              np.zeros(0), 1.0, 0, out)
    still = np.empty((1, 12))
    _kernels.derivative_batch(state, np.zeros((1, 6)), prm, np.zeros((1, 6)), np.eye(6), np.zeros((0, 0)),
                              np.zeros(0), np.zeros(0), 1.0, 0, still)
    force = np.zeros(6)
    force[:3] = (v.buoyancy / (v.weight / v.mass) + v.added_mass[:3]) * fluid[0, 3:]
    assert np.allclose(out[0, 6:] - still[0, 6:], np.linalg.solve(v.mass_matrix, force), atol=1e-12)


# ------------------------------------------------------------------ faults
@pytest.mark.parametrize("kind", ["loss", "stuck"])
def test_thruster_fault_from_its_onset(kind):
    fault = ThrusterFault(kind=kind, n_thrusters=2, loss_min=0.5, loss_max=0.5, onset_min=0.2, onset_max=0.2)
    sc = get_scenario("field", conditions=OceanConditions(fault=fault), duration=1.0)
    sim = BatchSimulator(sc, 3)
    rngs = [np.random.default_rng(i) for i in range(3)]
    sim.reset_envs(np.arange(3), rngs)
    gain_col = sim.info_slices["thruster_gain"]
    action = np.tile([0.5, 0.2, -0.3, 0.1, 0.1, 0.2], (3, 1))
    for k in range(40):
        if k == 20:
            u_before = sim.u.copy()
        sim.advance(action + 0.01 * k, rngs)
        info = sim.last_info
        active = info[:, sim.info_slices["fault_active"]]
        assert np.all(active == (1.0 if k >= 20 else 0.0)), k
    mask = sim.ocean.fault_mask
    assert mask.sum(axis=1).tolist() == [2, 2, 2]
    if kind == "loss":
        assert np.allclose(info[:, gain_col][mask], 0.5) and np.all(info[:, gain_col][~mask] == 1.0)
        # the faulty thrusters get half their (unsaturated) command
        assert np.all(np.abs(sim.u[mask]) <= np.abs(sim.u[~mask]).max() + 1e-9)
    else:
        assert np.allclose(sim.u[mask], u_before[mask])  # held at the command before the onset
        assert not np.allclose(sim.u[~mask], u_before[~mask])


def test_fault_probability_and_count_validated_against_the_actuator():
    with pytest.raises(ValueError, match="conditions.fault.n_thrusters"):
        BatchSimulator(get_scenario("field", conditions=OceanConditions(fault=ThrusterFault(n_thrusters=9))), 1)
