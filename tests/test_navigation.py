"""Navigation sensors and the estimator (docs/ocean.md); the ocean tiers as environments (check_env, batching,
bad input, finiteness)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rov_gym  # noqa: F401  (registers the ids)
from rov_gym import ROVTrackEnv, ROVTrackVectorEnv
from rov_gym import _ocean_kernels as ok
from rov_gym.ocean import GRAVITY, Navigation, OceanConditions, SensorSpec
from rov_gym.ocean_tiers import TIER_ENV_IDS, TIERS
from rov_gym.scenarios import SCENARIOS, get_scenario
from rov_gym.simulator import BatchSimulator

QUIET = {"noise": 0.0, "bias": "none", "dropout": "none", "range_noise": 0.0, "outlier_probability": 0.0}


def _nav_sim(n: int = 4, mode: str = "raw", duration: float = 3.0, **sensors: dict) -> BatchSimulator:
    nav = Navigation(mode=mode, **sensors)
    sc = get_scenario("field", conditions=OceanConditions(navigation=nav), duration=duration)
    sim = BatchSimulator(sc, n)
    sim.reset_envs(np.arange(n), [np.random.default_rng(10 + i) for i in range(n)])
    return sim


def _run(sim: BatchSimulator, steps: int, record=lambda sim: None, action=(0.3, -0.2, 0.1, 0.0, 0.0, 0.2)) -> list:
    rngs = [np.random.default_rng(i) for i in range(sim.n)]
    action = np.tile(action, (sim.n, 1))
    out = []
    for _ in range(steps):
        sim.advance(action, rngs)
        out.append(record(sim))
    return out


def test_sensor_rate_and_latency():
    """A noiseless USBL at 2 Hz, 0.3 s late, delivers at steps 30, 80, 130, ... the true position of 50 steps
    earlier (0, 50, 100, ...), held in between."""
    usbl = {**QUIET, "rate": 2.0, "latency": 0.3}
    sim = _nav_sim(2, usbl=usbl)
    truth, held = [], []
    for rec in _run(sim, 200, lambda s: (s.state[:, :3].copy(), s.ocean.held[:, ok.S_USBL].copy())):
        truth.append(rec[0])
        held.append(rec[1])
    truth, held = np.array(truth), np.array(held)  # index k: after step k + 1
    for k in range(30, 200):
        step = k + 1
        last_delivery = 30 + 50 * ((step - 30) // 50)
        measured = last_delivery - 30
        expected = truth[measured - 1] if measured > 0 else None
        if expected is not None:
            assert np.allclose(held[k], expected, atol=1e-12), step


def test_dvl_loses_bottom_lock_above_its_range():
    sim = _nav_sim(2, dvl={**QUIET, "rate": 10.0, "max_altitude": 25.0})  # seabed at 30 m, vehicle at ~2-4 m
    valid = _run(sim, 50, lambda s: s.ocean.valid[:, ok.S_DVL].copy())
    assert not np.any(np.array(valid)[10:])
    sim = _nav_sim(2, dvl={**QUIET, "rate": 10.0, "max_altitude": 50.0})
    assert np.all(np.array(_run(sim, 50, lambda s: s.ocean.valid[:, ok.S_DVL].copy())))


@pytest.mark.parametrize("kind", ["iid", "burst"])
def test_dropout_fraction_and_burst_length(kind):
    q, length = 0.2, 5.0
    depth = {**QUIET, "rate": 100.0, "dropout": kind, "dropout_probability": q, "burst_length": length}
    sim = _nav_sim(64, depth=depth, duration=20.0)
    lost = ~np.array(_run(sim, 1500, lambda s: s.ocean.valid[:, ok.S_DEPTH] > 0))
    assert lost.mean() == pytest.approx(q, abs=0.02)
    # mean length of the runs of lost samples
    runs = []
    for col in lost.T:
        edges = np.flatnonzero(np.diff(np.concatenate([[0], col.astype(int), [0]])))
        runs.extend(edges[1::2] - edges[::2])
    expected = 1 / (1 - q) if kind == "iid" else length
    assert np.mean(runs) == pytest.approx(expected, rel=0.1)


def test_bias_random_walk_and_gauss_markov_variance():
    """Var b(T) = b0^2 + walk^2 T (random walk); stays b_std^2 (Gauss-Markov), over 1024 environments."""
    gyro = {**QUIET, "rate": 100.0, "bias": "random_walk", "bias_std": 0.01, "bias_walk": 0.02}
    ahrs = {**QUIET, "rate": 50.0, "bias": "gauss_markov", "bias_std": 0.03, "bias_tau": 2.0}
    sim = _nav_sim(1024, gyro=gyro, ahrs=ahrs, duration=20.0)
    b = _run(sim, 500, lambda s: (s.ocean.bias[:, ok.S_GYRO, 0].copy(), s.ocean.bias[:, ok.S_AHRS, 2].copy()))
    assert b[-1][0].var() == pytest.approx(0.01**2 + 0.02**2 * 5.0, rel=0.1)
    assert b[-1][1].var() == pytest.approx(0.03**2, rel=0.1)
    lag = 200  # 2 s = tau
    c = np.corrcoef(b[-1 - lag][1], b[-1][1])[0, 1]
    assert c == pytest.approx(np.exp(-1), abs=0.06)


def test_usbl_outliers_and_range_noise():
    usbl = {**QUIET, "rate": 10.0, "latency": 0.0, "noise": 0.0, "range_noise": 0.01, "outlier_probability": 0.1,
            "outlier_std": 5.0}
    sim = _nav_sim(32, usbl=usbl, duration=10.0)
    rec = _run(sim, 600, lambda s: (s.ocean.held[:, ok.S_USBL].copy(), s.ocean.truth.copy()))
    err = np.array([r[0] for r in rec[::10]])  # held values at delivery steps (rate 10 Hz, no latency)
    truth = np.array([rec[k][1][np.arange(32), (k + 1) % rec[k][1].shape[1]][:, :3] for k in range(0, 600, 10)])
    e = np.linalg.norm(err - truth, axis=-1)
    r = np.linalg.norm(truth, axis=-1)
    big = e > 8 * 0.01 * r * np.sqrt(3)
    assert big.mean() == pytest.approx(0.1, abs=0.04)
    assert np.median(e[~big] / r[~big]) == pytest.approx(0.01 * 1.54, rel=0.2)  # chi(3) median 1.54


def test_raw_observation_is_the_held_samples():
    sim = _nav_sim(3, mode="raw")
    _run(sim, 30)
    held = sim.ocean.held
    obs = sim.last_obs
    assert np.array_equal(obs[:, :2], held[:, ok.S_USBL, :2])
    assert np.array_equal(obs[:, 2], held[:, ok.S_DEPTH, 0])
    assert np.array_equal(obs[:, 3:6], held[:, ok.S_AHRS])
    assert np.array_equal(obs[:, 6:9], held[:, ok.S_DVL])
    assert np.array_equal(obs[:, 9:12], held[:, ok.S_GYRO])
    assert np.array_equal(sim.last_info[:, sim.info_slices["raw_eta"]], obs[:, :6])


def _estimator_errors(estimator: dict | None = None, n: int = 16, duration: float = 20.0, **sensors: dict) -> dict:
    """Open-loop run of the estimator (the ``_run`` manoeuvre) after 2 s: errors, variances, raw fixes."""
    nav = {} if estimator is None else {"estimator": estimator}
    sim = _nav_sim(n, mode="estimator", duration=duration, **nav, **sensors)
    rec = _run(sim, int(round(duration / 0.01)), lambda s: (
        s.last_obs[:, :12].copy(), s.state[:, :12].copy(), s.last_info[:, s.info_slices["estimate_variance"]].copy(),
        s.last_info[:, s.info_slices["raw_eta"]].copy()))
    est, true, var, raw = (np.array([r[j] for r in rec])[200:] for j in range(4))
    err = est - true
    err[..., 3:6] = (err[..., 3:6] + np.pi) % (2 * np.pi) - np.pi
    return {"err": err, "var": var, "raw_err": raw[..., :2] - true[..., :2]}


def _inside_3_sigma(r: dict) -> np.ndarray:
    """Fraction of |error| <= 3 sigma per axis: position x, y, z, attitude phi, theta, psi."""
    return (np.abs(r["err"][..., :6]) <= 3 * np.sqrt(r["var"][..., [0, 1, 2, 6, 7, 8]])).mean(axis=(0, 1))


def test_estimator_tracks_the_true_state_within_its_covariance():
    """Over 20 s of the ocean-nav sensors, the position and attitude errors stay within 3 sigma of the filter's own
    variance (measured, 16 envs: 100 % horizontally, 99.7 % in depth, 99.6 % in roll, 99.2 % in pitch, 100 % in
    heading; mean e^2/sigma^2 0.71 and 1.07 horizontally, 1.13 and 1.12 in roll and pitch), and the position beats
    the raw USBL fix by far (0.03 against 0.6 m RMS).

    The manoeuvre spins at ~2 rad/s with ~0.3 rad of pitch: ``r tan(theta)`` couples the yaw rate into the roll
    rate, so the attitude prediction must take ``T(Theta)`` half a step ahead and the mean of two gyro samples;
    with ``T`` at the step's start and the last sample alone the roll and pitch errors are 2e-3 rad against a
    sigma of 5e-4 (~70 % inside, e^2/sigma^2 ~20).
    """
    r = _estimator_errors()
    inside = _inside_3_sigma(r)
    assert inside[:5].min() > 0.98 and inside[5] > 0.98, inside
    nees = (r["err"][..., :5] ** 2 / r["var"][..., [0, 1, 2, 6, 7]]).mean(axis=(0, 1))
    assert np.all((0.6 < nees) & (nees < 1.6)), nees
    assert np.sqrt(np.mean(r["err"][..., :2] ** 2)) < 0.2 * np.sqrt(np.mean(r["raw_err"] ** 2))
    assert np.sqrt(np.mean(r["err"][..., 6:9] ** 2)) < 0.03


def test_the_heading_bias_estimate_is_what_keeps_the_filter_consistent():
    """A constant 5 deg (std) AHRS heading bias turns the DVL velocity by an angle the white-noise model does not
    carry. Without the heading-bias state more horizontal errors leave the filter's 3 sigma and the position error
    grows (measured in this manoeuvre: 97.8 % inside against the shipped filter's 100 %, 0.053 m RMS against 0.035;
    in closed loop 67 % against 99.8 %, docs/ocean.md "Diagnosis")."""
    ahrs = {"bias": "gauss_markov", "bias_std": (0.0, 0.0, np.deg2rad(5.0)), "bias_tau": 1e9}
    without, shipped = (_estimator_errors({"heading_bias": on}, ahrs=ahrs) for on in (False, True))
    assert _inside_3_sigma(without)[:2].min() < 0.985 < 0.995 < _inside_3_sigma(shipped)[:2].min()

    def rms(r: dict) -> float:
        return float(np.sqrt(np.mean(r["err"][..., :2] ** 2)))

    assert rms(without) > 1.3 * rms(shipped)


def test_the_filter_estimates_a_constant_ahrs_heading_bias():
    """A 5 deg (std) AHRS heading bias, constant: after 20 s of surging ahead (at ~1 m/s) the estimated d is within 3
    of its own sigma of the bias, its RMS error a fraction of the bias (measured 0.6 deg against 5), and so is the
    observed heading's. (The bias shows as the dead-reckoned track turned against the USBL fixes: observable when
    the vehicle translates.)"""
    bias = np.deg2rad(5.0)
    ahrs = {"bias": "gauss_markov", "bias_std": (0.0, 0.0, bias), "bias_tau": 1e9}
    sim = _nav_sim(8, mode="estimator", duration=20.0, ahrs=ahrs)
    _run(sim, 2000, action=(0.6, 0.1, 0.0, 0.0, 0.0, 0.0))
    true_bias = sim.ocean.bias[:, ok.S_AHRS, 2]
    assert np.abs(true_bias).max() > np.deg2rad(1.0)  # the draws are not all near zero
    d, sd = sim.ocean.est[:, ok.E_HEADING], np.sqrt(sim.ocean.est[:, ok.E_PH + ok.N_H * ok.N_H - 1])
    assert np.all(np.abs(d - true_bias) < 3 * sd), np.rad2deg([d - true_bias, sd])
    assert np.sqrt(np.mean((d - true_bias) ** 2)) < 0.3 * np.sqrt(np.mean(true_bias**2))
    heading_err = (sim.last_obs[:, 5] - sim.state[:, 5] + np.pi) % (2 * np.pi) - np.pi
    assert np.sqrt(np.mean(heading_err**2)) < 0.3 * np.sqrt(np.mean(true_bias**2))


def test_accelerometer_measures_the_specific_force():
    """A noiseless accelerometer delivers ``R^T (a - g e_z)``, ``a`` the mean NED acceleration over the step."""
    accel = {**QUIET, "rate": 100.0}
    sim = _nav_sim(3, accel=accel)
    rec = _run(sim, 40, lambda s: (s.state[:, :12].copy(), s.ocean.held[:, ok.S_ACCEL].copy()))
    for (before, _), (now, f) in zip(rec[:-1], rec[1:], strict=True):
        for e in range(3):
            def ned_velocity(x):
                return _kernels_rotation(x[3:6]) @ x[6:9]
            a = (ned_velocity(now[e]) - ned_velocity(before[e])) / sim.scenario.dt
            expected = _kernels_rotation(now[e, 3:6]).T @ (a - np.array([0.0, 0.0, GRAVITY]))
            assert np.allclose(f[e], expected, atol=1e-9)


def _kernels_rotation(att: np.ndarray) -> np.ndarray:
    """``R = Rz(psi) Ry(theta) Rx(phi)`` (body -> NED)."""
    cf, sf, ct, st, cp, sp = np.cos(att[0]), np.sin(att[0]), np.cos(att[1]), np.sin(att[1]), np.cos(att[2]), \
        np.sin(att[2])
    return np.array([[cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
                     [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
                     [-st, ct * sf, ct * cf]])


def test_a_long_dvl_outage_keeps_the_estimate_consistent():
    """The DVL lost half of the time in bursts of 5 s: the accelerometer dead-reckons the velocity, the covariance
    grows with it, and the position stays within 3 sigma (measured: 99 %) and well under the raw USBL's error."""
    dvl = {"dropout": "burst", "dropout_probability": 0.5, "burst_length": 40.0}
    r = _estimator_errors(dvl=dvl)
    inside = _inside_3_sigma(r)
    assert inside[:2].min() > 0.97, inside
    assert np.sqrt(np.mean(r["err"][..., :2] ** 2)) < 0.3 * np.sqrt(np.mean(r["raw_err"] ** 2))


def test_estimator_handles_the_usbl_latency():
    """A USBL fix 0.8 s late, applied through the clone of its measurement time, gives about the error of a fix on
    time; applied as if current it would be off by the distance travelled in 0.8 s."""
    def position_rms(latency: float) -> tuple[float, float]:
        usbl = {**QUIET, "rate": 1.0, "latency": latency, "noise": 0.02}
        sim = _nav_sim(8, mode="estimator", duration=10.0, usbl=usbl)
        rec = _run(sim, 900, lambda s: (s.last_obs[:, :3].copy(), s.state[:, :3].copy(), s.state[:, 6:9].copy()))
        est, true = np.array([r[0] for r in rec])[300:], np.array([r[1] for r in rec])[300:]
        speed = np.linalg.norm(np.array([r[2] for r in rec])[300:], axis=-1).mean()
        return float(np.sqrt(np.mean((est - true) ** 2))), float(speed)

    on_time, _ = position_rms(0.0)
    late, speed = position_rms(0.8)
    assert late < 1.5 * on_time + 0.01
    assert late < 0.2 * speed * 0.8


# ------------------------------------------------------------------ the tiers as environments
@pytest.mark.parametrize("tier", sorted(TIER_ENV_IDS))
def test_check_env_on_every_tier_id(tier):
    env = gym.make(TIER_ENV_IDS[tier], duration=2.0)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert obs.shape == (31,) and "current" in info
    env.close()


def test_tier_seed_sets_are_disjoint_from_each_other_and_from_field():
    names = ["field", *TIERS]
    seen: dict[int, str] = {}
    for name in names:
        sc = SCENARIOS[name]
        for s in (*sc.train_seeds, *sc.validation_seeds, *sc.test_seeds):
            assert s not in seen, (name, seen.get(s))
            seen[s] = name


def test_tiers_combine_with_any_reference():
    sc = get_scenario("paper-example-2", conditions="ocean-nav", duration=1.0)
    assert sc.conditions is TIERS["ocean-nav"] and sc.trajectory == "helix"
    env = ROVTrackEnv(sc)
    env.reset(seed=1)
    _, _, _, _, info = env.step(np.zeros(6))
    assert info["sensor_valid"].dtype == bool and info["estimate_variance"].shape == (12,)


def test_vector_env_equals_single_envs_on_a_tier():
    n, steps = 3, 60
    venv = ROVTrackVectorEnv(n, "ocean-fault", autoreset_mode="disabled", duration=1.0)
    obs_v, _ = venv.reset(seed=5)
    singles = [ROVTrackEnv("ocean-fault", duration=1.0) for _ in range(n)]
    obs_s = [e.reset(seed=5 + i)[0] for i, e in enumerate(singles)]
    assert np.array_equal(obs_v, np.array(obs_s))
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, n, 6))
    for a in actions:
        obs_v, rew_v, _, _, info_v = venv.step(a)
        for i, e in enumerate(singles):
            o, r, _, _, info = e.step(a[i])
            assert np.array_equal(o, obs_v[i]) and r == rew_v[i]
            assert np.array_equal(info["estimate_variance"], info_v["estimate_variance"][i])


def test_nothing_non_finite_reaches_observation_or_reward():
    """Random actions under harsh random conditions (strong current and waves, many faults, lossy sensors)."""
    rng = np.random.default_rng(7)
    for trial in range(4):
        cond = {
            "current": {"speed_mean": rng.uniform(0, 1.5), "speed_max": 2.0, "speed_std": rng.uniform(0, 0.5),
                        "profile": ["uniform", "linear", "power"][trial % 3]},
            "waves": {"hs": rng.uniform(0, 4), "tp": rng.uniform(2, 15), "n_components": 8},
            "fault": {"kind": ["loss", "stuck"][trial % 2], "n_thrusters": 3, "onset_min": 0.0, "onset_max": 1.0,
                      "loss_max": 1.0},
            "navigation": {"mode": ["raw", "estimator"][trial % 2],
                           "dvl": {"rate": 5.0, "dropout": "burst", "dropout_probability": 0.6, "burst_length": 30},
                           "usbl": {"rate": 1.0, "latency": 2.0, "dropout_probability": 0.5,
                                    "outlier_probability": 0.5, "outlier_std": 50.0}},
            "water_depth": rng.uniform(1, 100),
        }
        venv = ROVTrackVectorEnv(4, "ocean-current", conditions=cond, duration=3.0)
        venv.reset(seed=trial)
        for _ in range(300):
            obs, rew, term, trunc, info = venv.step(rng.uniform(-1, 1, (4, 6)))
            assert np.isfinite(obs).all() and np.isfinite(rew).all()


@pytest.mark.parametrize(("conditions", "error", "text"), [
    ({"current": {"speed_tau": 0.0}}, ValueError, "conditions.current.speed_tau must be finite and > 0"),
    ({"current": {"speed_mean": 2.0}}, ValueError, "conditions.current.speed_mean must be finite and in"),
    ({"current": {"profile": "log"}}, ValueError, "conditions.current.profile must be one of"),
    ({"current": {"speed_std": "0.1"}}, TypeError, "conditions.current.speed_std must be a real number"),
    ({"current": {"speed": 1.0}}, ValueError, "unknown conditions.current key"),
    ({"waves": {"hs": -1.0}}, ValueError, "conditions.waves.hs must be finite and >= 0"),
    ({"waves": {"tp": float("nan")}}, ValueError, "conditions.waves.tp must be finite"),
    ({"waves": {"n_components": 0}}, ValueError, "conditions.waves.n_components must be an integer"),
    ({"waves": {"spectrum": "bretschneider"}}, ValueError, "conditions.waves.spectrum must be one of"),
    ({"waves": {"gamma": 0.5}}, ValueError, "conditions.waves.gamma"),
    ({"fault": {"kind": "fire"}}, ValueError, "conditions.fault.kind must be one of"),
    ({"fault": {"probability": 1.5}}, ValueError, "conditions.fault.probability"),
    ({"fault": {"loss_min": 0.9, "loss_max": 0.5}}, ValueError, "conditions.fault.loss_max"),
    ({"fault": {"onset_min": -1.0}}, ValueError, "conditions.fault.onset_min"),
    ({"navigation": {"mode": "oracle"}}, ValueError, "conditions.navigation.mode must be one of"),
    ({"navigation": {"dvl": {"rate": 0.0}}}, ValueError, "conditions.navigation.dvl.rate must be finite and > 0"),
    ({"navigation": {"usbl": {"latency": -0.1}}}, ValueError, "conditions.navigation.usbl.latency"),
    ({"navigation": {"gyro": {"noise": [0.1, 0.2]}}}, ValueError, "conditions.navigation.gyro.noise must be"),
    ({"navigation": {"ahrs": {"bias": "drift"}}}, ValueError, "conditions.navigation.ahrs.bias must be one of"),
    ({"navigation": {"depth": {"dropout_probability": 1.0}}}, ValueError,
     "conditions.navigation.depth.dropout_probability"),
    ({"navigation": {"dvl": {"burst_length": 0.5}}}, ValueError, "conditions.navigation.dvl.burst_length"),
    ({"navigation": {"usbl": {"colour": 1}}}, ValueError, "unknown conditions.navigation.usbl key"),
    ({"navigation": {"estimator": {"accel_psd": 0.0}}}, ValueError, "conditions.navigation.estimator.accel_psd"),
    ({"navigation": {"estimator": {"accelerometer": 1}}}, TypeError,
     "conditions.navigation.estimator.accelerometer must be a bool"),
    ({"navigation": {"accel": {"noise": -0.1}}}, ValueError, "conditions.navigation.accel.noise"),
    ({"water_depth": 0.0}, ValueError, "conditions.water_depth must be finite and > 0"),
    ({"tides": 1}, ValueError, "unknown conditions key"),
    ("ocean-storm", ValueError, "unknown conditions 'ocean-storm'"),
    (3, TypeError, "conditions must be"),
])
def test_every_new_parameter_has_a_named_error(conditions, error, text):
    with pytest.raises(error, match=text.replace("(", r"\(").replace("[", r"\[")):
        get_scenario("field", conditions=conditions)


def test_sensor_spec_is_validated_where_it_is_used():
    with pytest.raises(ValueError, match="conditions.navigation.usbl.rate"):
        Navigation(usbl=SensorSpec(rate=-1.0))


def test_a_conditions_dict_changes_only_the_parts_it_names():
    sc = get_scenario("ocean-nav", conditions={"waves": None})
    assert sc.conditions.waves is None and sc.conditions.navigation == TIERS["ocean-nav"].navigation
    assert get_scenario("field", conditions={"waves": {"hs": 1.0}}).conditions.current is None


@pytest.mark.parametrize("tier", sorted(TIERS))
def test_every_info_array_is_written_on_every_step(tier):
    """The info rows are recycled arrays: a column a model does not write would leak stale memory."""
    venv = ROVTrackVectorEnv(2, tier, duration=1.0)
    venv.reset(seed=0)
    for _ in range(5):
        _, _, _, _, info = venv.step(np.zeros((2, 6)))
        for key, value in info.items():
            if isinstance(value, np.ndarray) and value.dtype.kind == "f":
                assert np.isfinite(value).all(), key
    if TIERS[tier].waves is None:
        assert np.all(info["wave_velocity"] == 0.0)


def test_m4_tracks_under_ocean_nav_about_as_well_as_its_estimate_allows():
    """Closed loop, M4 on ocean-nav (4 test seeds, 20 s): the position RMSE over t >= t_ss stays under 0.12 m.

    Why that bound: M4 tracks the estimate, so its error is about the estimate's (0.05 m RMS horizontally over 8
    seeds and 40 s: USBL fixes of 5 cm + 1 % of the range fused with the DVL); 0.12 m leaves a factor two for the
    short run. With a constant-velocity prediction instead of the accelerometer (the 8 Hz, 50 ms late DVL held
    between samples) M4 and the filter fall into a limit cycle: 0.56-0.74 m (docs/ocean.md "Diagnosis").
    """
    from evaluate.studies.ocean_navigation import Case, run_case

    r = run_case(Case("shipped"), 4, duration=20.0)
    assert r["pos_ss"] < 0.12 and r["att_ss"] < 0.06, r
    assert r["inside_3sigma"] > 0.98, r


# ------------------------------------------------------------------ the delayed USBL fix
def _filter_run(x, P, Pv, fix, steps: int, q_heading: float) -> None:
    """``steps`` prediction / DVL / depth steps of the position filters (the same accelerations and measurements on
    every call), the clones in flight in ``fix`` carried along."""
    rng = np.random.default_rng(1)
    h, ph, w = 0.01, np.empty(5), np.empty(fix.shape[1])
    for k in range(1, steps + 1):
        f = ok._predict(x, P, Pv, h, 3e-3, q_heading, rng.normal(0.0, 0.5, 3))
        if ok._fixes_in_flight(fix):
            ok._clone_predict(fix, h, *f)
        m = np.zeros(ok.M_SIZE)
        m[ok.M_DVL:ok.M_DVL + 3], m[ok.M_DVL_OK] = rng.normal(0.0, 0.3, 3), k % 12 == 0
        m[ok.M_DEPTH], m[ok.M_DEPTH_OK] = rng.normal(0.0, 1.0), k % 5 == 0
        ok._position_measurements(x, P, Pv, m, 1e-4, 1e-4, 3e-4, ph, fix, w)


def _usbl_update(x, P, Pv, z, r) -> None:
    """The textbook sequential scalar updates of the position by a fix ``z`` (NumPy, the reference)."""
    for a in range(2):
        s = P[a, a] + r[a]
        k_gain = P[:, a] / s
        x[:5] += k_gain * (z[a] - x[a])
        P -= np.outer(P[:, a], P[:, a]) / s
    s = Pv[0] + r[2]
    innov = z[2] - x[ok.X_PZ]
    x[ok.X_PZ] += Pv[0] / s * innov
    x[ok.X_VZ] += Pv[1] / s * innov
    Pv[:] = Pv[0] - Pv[0] ** 2 / s, Pv[1] - Pv[0] * Pv[1] / s, Pv[2] - Pv[1] ** 2 / s


def _delayed_fix_both_ways(heading_bias: bool, latency: int = 50) -> tuple[list, list, np.ndarray]:
    """The posterior after a USBL fix measured ``latency`` steps ago: through the clone (the shipped form), and by
    re-propagation (the fix applied to the posterior of its time, the steps since run again)."""
    rng = np.random.default_rng(3)
    a = rng.normal(size=(5, 5))
    P0 = a @ a.T * 0.01 + np.diag([0.04, 0.04, 1e-3, 1e-3, 1e-3])
    P0[4, :] *= 0.1  # the heading bias d: sigma ~2 deg
    P0[:, 4] *= 0.1
    x0 = rng.normal(0.0, 1.0, ok.N_X)
    q_heading = 1e-4 if heading_bias else 0.0
    if not heading_bias:  # d = 0, known: the filter is linear
        x0[ok.X_HEADING], P0[4, :], P0[:, 4] = 0.0, 0.0, 0.0
    Pv0 = np.array([0.01, 0.002, 0.004])
    z, r = x0[[ok.X_PX, ok.X_PY, ok.X_PZ]] + np.array([0.3, -0.2, 0.05]), np.array([0.01, 0.01, 4e-4])
    fix = np.zeros((ok.N_X + 3 + 1 + ok.FM_SIZE, 3))
    fix[ok.N_X + 4 + ok.FM_STEP] = -1.0
    idle = fix.copy()  # no clone in flight
    clone = [x0.copy(), P0.copy(), Pv0.copy()]
    ok._clone_open(fix, 0, 0, *clone)
    _filter_run(*clone, fix, latency, q_heading)
    ok._clone_fix(fix, 0, z, r, *clone, np.empty(ok.N_X), np.empty(3))
    again = [x0.copy(), P0.copy(), Pv0.copy()]
    _usbl_update(*again, z, r)
    _filter_run(*again, idle, latency, q_heading)
    without = [x0.copy(), P0.copy(), Pv0.copy()]
    _filter_run(*without, idle, latency, q_heading)
    return clone, again, without[0]


def test_a_late_usbl_fix_through_its_clone_equals_the_re_propagation():
    """The linear filter (heading bias known): the fix 50 steps late applied in O(1) through the clone's
    cross-covariance equals applying it at its time and running the 50 steps (predictions, 4 DVL and 10 depth
    updates) again, to round-off: the estimate and the covariance. With the heading bias estimated (an EKF: the
    re-propagation re-linearises) the two differ by a small fraction of the fix's correction (d: sigma ~2 deg)."""
    clone, again, without = _delayed_fix_both_ways(heading_bias=False)
    assert np.abs(clone[0] - without).max() > 0.05  # the fix moves the estimate
    for ours, ref in zip(clone, again, strict=True):
        assert np.allclose(ours, ref, rtol=1e-10, atol=1e-12), np.abs(ours - ref).max()
    clone, again, without = _delayed_fix_both_ways(heading_bias=True)
    correction = np.abs(again[0] - without).max()
    assert np.abs(clone[0] - again[0]).max() < 0.02 * correction  # measured: 0.3 %
    assert np.abs(clone[1] - again[1]).max() < 2e-3 * np.abs(again[1]).max()  # measured: 2e-4
