"""Tests for evaluate.metrics.tracking against hand-computed values on synthetic signals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evaluate.metrics import tracking as m

DT = 0.01


def _t(duration: float, dt: float = DT) -> np.ndarray:
    return np.arange(round(duration / dt) + 1) * dt


# ------------------------------------------------------------------ RMSE
def test_rmse_constant_error_is_abs_constant() -> None:
    t = _t(2.0)
    c = np.array([0.5, -2.0, 3.0, 0.0, -1e-3, 0.1])
    e = np.broadcast_to(c, (t.size, 6))
    np.testing.assert_allclose(m.rmse(e), np.abs(c), rtol=1e-12)
    np.testing.assert_allclose(m.rmse(e, t, 0.7), np.abs(c), rtol=1e-12)


def test_rmse_sinusoid_whole_periods() -> None:
    A, period, n_per = 2.5, 0.5, 40
    t = np.arange(3 * n_per) * (period / n_per)  # 3 whole periods, end point excluded
    e = np.zeros((t.size, 6))
    e[:, 0] = A * np.sin(2 * np.pi * t / period)
    e[:, 5] = -A * np.cos(2 * np.pi * t / period)
    r = m.rmse(e, t)
    assert r[0] == pytest.approx(A / math.sqrt(2), rel=1e-12)
    assert r[5] == pytest.approx(A / math.sqrt(2), rel=1e-12)
    np.testing.assert_array_equal(r[1:5], 0.0)


def test_rmse_window_excludes_early_samples() -> None:
    t = np.arange(10) * 1.0  # 0..9
    e = np.ones((10, 6))
    e[t < 5.0] = 10.0  # 5 early samples of 10, 5 late samples of 1
    np.testing.assert_allclose(m.rmse(e, t, t_start=5.0), 1.0)
    np.testing.assert_allclose(m.rmse(e, t, t_start=0.0), math.sqrt((5 * 100 + 5 * 1) / 10))
    # window start is inclusive: t >= 4 adds exactly one sample of 10
    np.testing.assert_allclose(m.rmse(e, t, t_start=4.0), math.sqrt((100 + 5) / 6))


def test_rmse_empty_window_raises_naming_t_start() -> None:
    t = _t(1.0)
    e = np.zeros((t.size, 6))
    with pytest.raises(ValueError, match="t_start"):
        m.rmse(e, t, t_start=1.5)
    with pytest.raises(ValueError, match="'t'"):
        m.rmse(e, t_start=0.5)  # a window without times is ambiguous


def test_rmse_batched_shape_and_values() -> None:
    t = _t(1.0)
    c = np.array([1.0, 2.0, 3.0])
    e = c[:, None, None] * np.ones((3, t.size, 6))
    r = m.rmse(e, t, 0.5)
    assert r.shape == (3, 6)
    np.testing.assert_allclose(r, np.repeat(c[:, None], 6, axis=1))


# ------------------------------------------------------------------ convergence
def test_convergence_exponential_decay_first_entry_ln50() -> None:
    t = _t(8.0)
    e0 = np.array([1.0, -2.0, 0.5, 3.0, -0.2, 0.25])  # all with 2 % band > 1e-3
    e = e0 * np.exp(-t)[:, None]
    first, settle = m.convergence_times(e, t, rel_band=0.02, abs_band=1e-3)
    target = math.log(50.0)  # exp(-t) = 0.02
    assert np.all(first >= target - 1e-12)
    assert np.all(first < target + DT)
    np.testing.assert_allclose(settle, first)  # monotone decay: never leaves once inside


def test_convergence_abs_band_dominates_for_small_initial_error() -> None:
    t = _t(5.0)
    e = np.full((t.size, 6), 0.01) * np.exp(-t)[:, None]  # 2 % of 0.01 = 2e-4 < 1e-3
    first, _ = m.convergence_times(e, t)
    target = math.log(10.0)  # 0.01 * exp(-t) = 1e-3
    assert np.all((first >= target - 1e-12) & (first < target + DT))


def test_convergence_enter_leave_reenter() -> None:
    t = np.arange(9) * 0.1
    seq = np.array([1.0, 0.5, 0.01, 0.01, 0.5, 0.3, 0.01, 0.01, 0.01])  # band = 0.02
    e = np.repeat(seq[:, None], 6, axis=1)
    first, settle = m.convergence_times(e, t, rel_band=0.02, abs_band=1e-3)
    np.testing.assert_allclose(first, 0.2)
    np.testing.assert_allclose(settle, 0.6)
    assert np.all(first < settle)


def test_convergence_never_inside_or_never_settled_is_nan() -> None:
    t = np.arange(5) * 0.1
    e = np.ones((5, 6))
    e[:, 1] = [1.0, 0.01, 0.01, 0.01, 0.5]  # enters at 0.1, leaves at the end -> not settled
    e[:, 2] = [1.0, 0.5, 0.3, 0.2, 0.01]  # enters at the very last sample
    e[:, 3] = 0.0  # inside from the start (abs band)
    first, settle = m.convergence_times(e, t)
    assert np.isnan(first[0]) and np.isnan(settle[0])
    assert first[1] == pytest.approx(0.1) and np.isnan(settle[1])
    assert first[2] == pytest.approx(0.4) and settle[2] == pytest.approx(0.4)
    assert first[3] == 0.0 and settle[3] == 0.0


def test_convergence_band_is_per_episode() -> None:
    t = _t(8.0)
    decay = np.exp(-t)[None, :, None]
    e = np.array([1.0, 100.0])[:, None, None] * decay * np.ones((2, t.size, 6))
    first, settle = m.convergence_times(e, t)
    assert first.shape == settle.shape == (2, 6)
    # same relative decay -> same time in both episodes (a pooled band would differ)
    target = math.log(50.0)
    assert np.all((first >= target - 1e-12) & (first < target + DT))
    np.testing.assert_allclose(first[0], first[1])


# ------------------------------------------------------------------ effort, chattering, saturation
def test_control_effort_constant_tau() -> None:
    t = _t(3.0, dt=0.1)
    tau = np.broadcast_to(np.array([1.0, 2.0, 0.0, -1.0, 0.0, 0.0]), (t.size, 6))
    assert m.control_effort(tau, t) == pytest.approx(6.0 * 3.0)
    np.testing.assert_allclose(m.control_effort_per_dof(tau, t), [3.0, 12.0, 0.0, 3.0, 0.0, 0.0])


def test_control_effort_zoh_nonuniform_ignores_last_sample() -> None:
    t = np.array([0.0, 1.0, 3.0])
    tau = np.zeros((3, 6))
    tau[:, 0] = [1.0, 2.0, 100.0]  # held: 1 over [0,1], 2 over [1,3]; last sample starts no interval
    assert m.control_effort(tau, t) == pytest.approx(1.0 * 1.0 + 4.0 * 2.0)


def test_control_effort_batched() -> None:
    t = _t(2.0, dt=0.5)
    tau = np.array([1.0, 3.0])[:, None, None] * np.ones((2, t.size, 6))
    np.testing.assert_allclose(m.control_effort(tau, t), [6 * 1.0 * 2.0, 6 * 9.0 * 2.0])
    assert m.control_effort_per_dof(tau, t).shape == (2, 6)


def test_chattering_square_wave() -> None:
    A = 1.5
    n_half, n_switch = 5, 7
    wave = A * np.repeat([(-1.0) ** k for k in range(n_switch + 1)], n_half)  # 7 sign changes
    tau = np.zeros((wave.size, 6))
    tau[:, 2] = wave
    tau[:, 4] = 0.5 * wave
    ch = m.chattering(tau)
    expected = np.zeros(6)
    expected[2] = n_switch * 2 * A
    expected[4] = n_switch * A
    np.testing.assert_allclose(ch, expected)
    assert m.chattering_total(tau) == pytest.approx(n_switch * 3 * A)
    # constant signal has no variation; batched shape
    batch = np.stack([tau, np.ones_like(tau)])
    np.testing.assert_allclose(m.chattering(batch)[1], 0.0)
    assert m.chattering_total(batch).shape == (2,)


def test_saturated_fraction_and_max_abs() -> None:
    sat = np.array([[True, False, False, True], [True, True, True, False]])
    np.testing.assert_allclose(m.saturated_fraction(sat), [0.5, 0.75])
    assert m.saturated_fraction(sat[0]) == pytest.approx(0.5)
    tau = np.zeros((4, 6))
    tau[:, 0] = [1.0, -3.0, 2.0, 0.0]
    tau[:, 5] = [-0.5, 0.1, 0.2, 0.4]
    np.testing.assert_allclose(m.max_abs(tau), [3.0, 0, 0, 0, 0, 0.5])
    assert m.max_abs(np.stack([tau, 2 * tau])).shape == (2, 6)


# ------------------------------------------------------------------ statistics
def test_summarize_known_array() -> None:
    v = np.arange(1.0, 21.0)  # n = 20
    s = m.summarize(v[::-1].copy())
    assert s["mean"] == pytest.approx(10.5)
    assert s["std"] == pytest.approx(math.sqrt(35.0))  # var(1..n, ddof=1) = n(n+1)/12
    assert s["worst"] == 20.0
    assert s["cvar90"] == pytest.approx(19.5)  # worst 10 % = {19, 20}
    assert int(s["n"]) == 20


def test_summarize_cvar_at_least_one_sample_and_single_episode() -> None:
    s = m.summarize(np.array([3.0, 9.0, 1.0, 4.0, 5.0]))
    assert s["cvar90"] == pytest.approx(9.0)
    # k = ceil(n / 10): n = 15 -> 2 samples, n = 30 -> 3 samples (no float round-off in the count)
    assert m.summarize(np.arange(1.0, 16.0))["cvar90"] == pytest.approx(14.5)
    assert m.summarize(np.arange(1.0, 31.0))["cvar90"] == pytest.approx(29.0)
    s1 = m.summarize(np.array([2.0]))
    assert s1["std"] == 0.0 and s1["cvar90"] == 2.0 and s1["worst"] == 2.0


def test_summarize_multidim_axis() -> None:
    v = np.arange(30.0).reshape(10, 3)  # episodes along axis 0
    s = m.summarize(v, axis=0)
    assert s["mean"].shape == (3,)
    np.testing.assert_allclose(s["worst"], v[-1])
    np.testing.assert_allclose(s["cvar90"], v[-1])
    s_t = m.summarize(v.T, axis=1)
    np.testing.assert_allclose(s_t["std"], s["std"])


def test_paired_ci_hand_computed() -> None:
    a = np.array([2.0, 2.0, 2.0, 2.0, 2.0])
    b = a + np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    r = m.paired_difference_ci(a, b)
    half = 2.7764451051977987 * math.sqrt(2.5) / math.sqrt(5)  # t_{0.975, 4} * sd / sqrt(n)
    assert r["mean"] == pytest.approx(3.0)
    assert r["low"] == pytest.approx(3.0 - half, rel=1e-9)
    assert r["high"] == pytest.approx(3.0 + half, rel=1e-9)
    assert r["n"] == 5
    assert r["relative"] == pytest.approx((5.0 - 2.0) / 2.0)


def test_paired_ci_clear_shift_excludes_zero_noise_includes_zero() -> None:
    rng = np.random.default_rng(12345)
    a = rng.normal(1.0, 0.2, size=(40, 6))
    b = a - 0.3 + rng.normal(0.0, 0.05, size=a.shape)  # b clearly better (lower) in every DOF
    r = m.paired_difference_ci(a, b)
    assert r["mean"].shape == (6,)
    assert np.all(r["high"] < 0.0)
    assert np.all(r["relative"] < 0.0)

    a2 = rng.normal(1.0, 0.2, size=200)
    b2 = a2 + rng.normal(0.0, 0.1, size=200)  # no true shift
    r2 = m.paired_difference_ci(a2, b2)
    assert r2["low"] < 0.0 < r2["high"]


def test_paired_ci_rejects_bad_input() -> None:
    with pytest.raises(ValueError):
        m.paired_difference_ci(np.ones(3), np.ones(4))
    with pytest.raises(ValueError):
        m.paired_difference_ci(np.ones(1), np.ones(1))


# ------------------------------------------------------------------ convenience
def test_window_label() -> None:
    assert m.window_label(0) == "t>=0.0s"
    assert m.window_label(5.0) == "t>=5.0s"
    assert m.window_label(np.float64(20)) == "t>=20.0s"


@pytest.mark.parametrize("batched", [False, True])
def test_episode_metrics_matches_components(batched: bool) -> None:
    rng = np.random.default_rng(0)
    t = _t(10.0, dt=0.05)
    shape = (3, t.size, 6) if batched else (t.size, 6)
    e = rng.normal(size=shape) * np.exp(-t)[:, None]
    tau_req = rng.normal(size=shape)
    tau_app = rng.normal(size=shape)
    sat = rng.random(shape[:-1]) < 0.3
    windows = {m.window_label(0.0): 0.0, m.window_label(5.0): 5.0}
    out = m.episode_metrics(t, e, tau_req, tau_app, sat, windows, rel_band=0.05, abs_band=1e-2)
    batch = shape[:-2]
    assert out["rmse[t>=5.0s]"].shape == batch + (6,)
    np.testing.assert_allclose(out["rmse[t>=5.0s]"], m.rmse(e, t, 5.0))
    assert np.all(out["rmse[t>=5.0s]"] < out["rmse[t>=0.0s]"])
    np.testing.assert_allclose(out["rmse_position[t>=0.0s]"], np.linalg.norm(m.rmse(e, t)[..., :3], axis=-1))
    np.testing.assert_allclose(out["rmse_attitude[t>=0.0s]"], np.linalg.norm(m.rmse(e, t)[..., 3:], axis=-1))
    first, settle = m.convergence_times(e, t, 0.05, 1e-2)
    np.testing.assert_array_equal(out["first_entry"], first)
    np.testing.assert_array_equal(out["settling"], settle)
    # zero-order hold: the last request starts no interval
    np.testing.assert_allclose(out["effort"], m.control_effort(tau_req, t))
    np.testing.assert_allclose(out["effort_applied"], m.control_effort(tau_app, t))
    assert out["effort"].shape == batch
    np.testing.assert_allclose(out["chattering_total"], m.chattering_total(tau_req[..., :-1, :]))
    np.testing.assert_allclose(out["saturated_fraction"], m.saturated_fraction(sat[..., :-1]))


def test_tracking_error_wraps_angles_only() -> None:
    eta = np.array([[1.0, 2.0, 3.0, 3.0, -3.0, 6.0]])
    eta_d = np.array([[0.5, 2.0, 1.0, -3.0, 3.0, 0.0]])
    e = m.tracking_error(eta, eta_d)
    np.testing.assert_allclose(e[0, :3], [0.5, 0.0, 2.0])
    np.testing.assert_allclose(e[0, 3:], [6.0 - 2 * np.pi, -6.0 + 2 * np.pi, 6.0 - 2 * np.pi])


def test_summarize_omit_nonfinite_per_entry_and_ci() -> None:
    v = np.array([[1.0, np.nan], [2.0, 4.0], [3.0, np.inf], [np.nan, 6.0]])
    s = m.summarize(v, omit_nonfinite=True)
    np.testing.assert_array_equal(s["n"], [3, 2])
    np.testing.assert_allclose(s["mean"], [2.0, 5.0])
    np.testing.assert_allclose(s["worst"], [3.0, 6.0])
    np.testing.assert_allclose(s["cvar90"], [3.0, 6.0])
    np.testing.assert_allclose(s["std"], [1.0, math.sqrt(2.0)])
    half = 4.302652729911275 * 1.0 / math.sqrt(3)  # t_{0.975, 2}
    assert s["ci_low"][0] == pytest.approx(2.0 - half) and s["ci_high"][0] == pytest.approx(2.0 + half)
    none = m.summarize(np.array([np.nan, np.inf]), omit_nonfinite=True)
    assert int(none["n"]) == 0 and np.isnan(none["mean"]) and np.isnan(none["cvar90"])
    # without omission a NaN propagates
    assert np.isnan(m.summarize(v)["mean"]).all()
