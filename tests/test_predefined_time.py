"""Lemma 1 and the sliding phase of M4, checked by direct numerical integration (docs/model.md#lemma-1).

The closed forms of :mod:`agents.predefined_time` are checked against integrations that use only
the differential equations, so a wrong ``ell``, a wrong ``T*`` or a wrong surface gain fails here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from agents import PredefinedTimeFuzzySMC
from agents.predefined_time import (
    ell,
    lemma1_rate,
    m4_bound,
    settling_time,
    settling_time_bound,
    validate_lemma1,
)

#: (alpha, sigma1, sigma2, sigma3): the paper's Table 3, and others spanning the allowed ranges.
LEMMA1_CASES = [
    (0.8, 1.0, 1.0, 1.0),  # Table 3
    (0.3, 1.5, 1.0, 1.0),  # sigma1 close to its limit 2 sqrt(sigma2 sigma3)
    (0.5, 0.0, 1.0, 2.0),  # sigma1 = 0: T* = Tc exactly
    (0.6, 0.4, 3.0, 0.2),
]
V0_SPAN = np.logspace(-6, 6, 25)


def rk4_time_to_zero(rate, v0: np.ndarray, dt: float, t_max: float) -> np.ndarray:
    """Integrate ``V_dot = rate(V)`` for a batch of ``V0`` with fixed-step RK4; the first time ``V`` hits 0.

    ``rate`` treats ``V < 0`` as 0, so the state is clipped at 0 once a step crosses it; the time
    returned is the end of the step that crossed. Near the end ``V ~ (T - t)^(2/(1-alpha))``, which
    a step of ``dt`` overshoots from up to about ``2/(1-alpha)`` steps before ``T``.
    """
    v = np.array(v0, dtype=float)
    t_hit = np.full(v.shape, np.inf)
    for k in range(1, int(math.ceil(t_max / dt)) + 1):
        k1 = rate(v)
        k2 = rate(v + 0.5 * dt * k1)
        k3 = rate(v + 0.5 * dt * k2)
        k4 = rate(v + dt * k3)
        v = np.maximum(v + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4), 0.0)
        t_hit = np.where((v <= 0.0) & ~np.isfinite(t_hit), k * dt, t_hit)
        if np.all(np.isfinite(t_hit)):
            break
    return t_hit


def quad_time_to_zero(rate, v0: float) -> float:
    """``T = integral_0^V0 dV / |V_dot(V)|``, by quadrature in ``u = log V`` (no closed form used).

    The part below ``V = 1e-300`` (less than 1e-29 s for these gains) is left out.
    """
    return quad(lambda u: math.exp(u) / -float(rate(math.exp(u))), math.log(1e-300), math.log(v0), epsabs=0,
                epsrel=1e-11, limit=400)[0]


# ------------------------------------------------------------------ closed forms
def test_ell_and_worst_case_values() -> None:
    assert ell(0.8, 1, 1, 1) == pytest.approx(1.0 / (0.2 * math.sqrt(3.0)), rel=1e-14)
    assert settling_time_bound(5.0, 1, 1, 1) == pytest.approx(10.0 / 3.0, rel=1e-14)  # 2 Tc / 3
    assert settling_time_bound(7.0, 0.0, 1.0, 2.0) == pytest.approx(7.0, rel=1e-14)  # sigma1 = 0: T* = Tc
    assert m4_bound(5.0, 3.0, 1, 1, 1) == pytest.approx(2.0 * 8.0 / 3.0, rel=1e-14)
    # the supremum of the exact settling time is T*
    for alpha, s1, s2, s3 in LEMMA1_CASES:
        assert settling_time(np.inf, 4.0, alpha, s1, s2, s3) == pytest.approx(settling_time_bound(4.0, s1, s2, s3))


@pytest.mark.parametrize("case", LEMMA1_CASES)
def test_lemma1_bound_by_direct_integration(case: tuple[float, float, float, float]) -> None:
    alpha, s1, s2, s3 = case
    tc = 5.0
    t_star = settling_time_bound(tc, s1, s2, s3)

    def rate(v: np.ndarray) -> np.ndarray:
        return lemma1_rate(v, tc, alpha, s1, s2, s3)

    # Time domain: V(t) from V0 in 1e-6 .. 1e6 reaches 0, never later than T*.
    dt = 5e-4
    t_rk4 = rk4_time_to_zero(rate, V0_SPAN, dt, 1.5 * tc)
    assert np.all(np.isfinite(t_rk4)), "V did not reach 0 within 1.5 Tc"
    assert np.all(t_rk4 <= t_star), f"settling times {t_rk4.max():.4f} s above T* = {t_star:.4f} s"
    assert np.all(np.diff(t_rk4) >= 0), "settling time must grow with V0"

    # Quadrature of dt = dV / V_dot: the same times, and the closed form agrees to 1e-8.
    t_quad = np.array([quad_time_to_zero(rate, v0) for v0 in V0_SPAN])
    np.testing.assert_allclose(t_rk4, t_quad, atol=(2.0 / (1.0 - alpha) + 1.0) * dt)
    np.testing.assert_allclose(settling_time(V0_SPAN, tc, alpha, s1, s2, s3), t_quad, rtol=1e-8, atol=1e-10)

    # T* is approached, not just bounded: the gap closes as V0 grows.
    gaps = np.array([t_star - quad_time_to_zero(rate, v0) for v0 in (1e6, 1e12, 1e24)])
    assert gaps[0] > 0 and np.all(gaps > -1e-9)
    assert np.all(np.diff(gaps) < 1e-9)
    assert gaps[-1] < 1e-2 * t_star


def test_lemma1_bound_fails_when_ell_is_wrong() -> None:
    """The integration test is sensitive: with ``ell`` halved the settling time exceeds T*."""
    alpha, s1, s2, s3, tc = 0.8, 1.0, 1.0, 1.0, 5.0
    half = 0.5 * ell(alpha, s1, s2, s3)

    def rate(v: np.ndarray) -> np.ndarray:
        return 0.5 * lemma1_rate(v, tc, alpha, s1, s2, s3)

    t = rk4_time_to_zero(rate, np.array([1e6]), 5e-4, 3 * tc)
    assert t[0] > settling_time_bound(tc, s1, s2, s3)
    assert t[0] == pytest.approx(float(settling_time(1e6, tc, alpha, s1, s2, s3, ell_value=half)), abs=2e-3)


# ------------------------------------------------------------------ parameter checks
@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"alpha": 0.0}, "alpha"),
        ({"alpha": 1.0}, "alpha"),
        ({"alpha": -0.2}, "alpha"),
        ({"alpha": 1.5}, "alpha"),
        ({"alpha": float("nan")}, "alpha"),
        ({"sigma1": -0.1}, "sigma1"),
        ({"sigma2": 0.0}, "sigma2"),
        ({"sigma3": -1.0}, "sigma3"),
        ({"sigma1": 2.0}, "sigma1\\^2"),  # 4 = 4 sigma2 sigma3: not strictly below
        ({"sigma1": 3.0}, "sigma1\\^2"),
        ({"tc": 0.0}, "tc"),
        ({"tc": -5.0}, "tc"),
    ],
)
def test_invalid_lemma1_parameters_name_themselves(kwargs: dict, name: str) -> None:
    full = {"alpha": 0.8, "sigma1": 1.0, "sigma2": 1.0, "sigma3": 1.0, "tc": 5.0, **kwargs}
    with pytest.raises(ValueError, match=name):
        validate_lemma1(**full)
    if "tc" not in kwargs:
        with pytest.raises(ValueError, match=name):
            ell(full["alpha"], full["sigma1"], full["sigma2"], full["sigma3"])
        with pytest.raises(ValueError, match=name):
            PredefinedTimeFuzzySMC(**{k: v for k, v in full.items() if k != "tc"})
    else:
        with pytest.raises(ValueError, match=name):
            settling_time_bound(full["tc"], 1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="tcs"):
        m4_bound(0.0, 5.0, 1, 1, 1)
    with pytest.raises(ValueError, match="tcr"):
        PredefinedTimeFuzzySMC(tcr=-1.0)


# ------------------------------------------------------------------ the sliding phase of M4
def rk4_scalar_odes(rate, e0: np.ndarray, dt: float, t_end: float, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Fixed-step RK4 of ``e_dot = rate(e)`` (elementwise); final ``e`` and first time ``|e| <= threshold``."""
    e = np.array(e0, dtype=float)
    t_hit = np.where(np.abs(e) <= threshold, 0.0, np.inf)
    for k in range(1, int(round(t_end / dt)) + 1):
        k1 = rate(e)
        k2 = rate(e + 0.5 * dt * k1)
        k3 = rate(e + 0.5 * dt * k2)
        k4 = rate(e + dt * k3)
        e = e + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        t_hit = np.where((np.abs(e) <= threshold) & ~np.isfinite(t_hit), k * dt, t_hit)
    return e, t_hit


@pytest.mark.parametrize("tcs", [1.5, 5.0, 9.0])
def test_errors_on_the_sliding_surface_vanish_before_t_star(tcs: float) -> None:
    """On ``s = 0``, ``e1_dot = -(pi ell / Tcs)(...)``: errors up to 100 m / 3 rad reach 0 before ``T*(Tcs)``."""
    rng = np.random.default_rng(7)
    n = 300
    e0 = np.concatenate([rng.uniform(-100.0, 100.0, (n, 3)), rng.uniform(-3.0, 3.0, (n, 3))], axis=1)
    e0[:4] = [[100.0, -100.0, 1e-3, 3.0, -3.0, 1e-6]] * 4  # include the extremes
    m4 = PredefinedTimeFuzzySMC(tcs=tcs)
    t_star = m4.sliding_phase_bound()
    dt = 1e-3
    threshold = 1e-11  # a fixed step of 1 ms resolves |e| down to about 1e-13 (then it chatters about 0)
    e_end, t_zero = rk4_scalar_odes(m4.sliding_phase_error_rate, e0, dt, t_star, threshold=threshold)
    assert np.all(np.isfinite(t_zero)), "some errors did not reach zero before T*(Tcs)"
    assert np.all(np.abs(e_end) <= threshold)
    assert t_zero.max() <= t_star
    # the closed form of one DOF's sliding time (with sigma21 = sigma2 n^((1-alpha)/2)) matches:
    # the time to the threshold is T(e0) - T(threshold)
    expected = m4.sliding_phase_time(e0) - m4.sliding_phase_time(threshold)
    np.testing.assert_allclose(t_zero, np.maximum(expected, 0.0), atol=2 * dt)
    # and 100 m is not trivially fast: it uses most of the budget
    assert t_zero.max() > 0.6 * t_star


def test_printed_sigma21_breaks_the_per_dof_bound() -> None:
    """The printed ``sigma21 = sigma2 n^((alpha-1)/2)`` lets one DOF's sliding time exceed ``T*(Tcs)``."""
    proof = PredefinedTimeFuzzySMC(sigma21_variant="proof")
    printed = PredefinedTimeFuzzySMC(sigma21_variant="printed")
    assert proof.sigma21 == pytest.approx(6**0.1) and printed.sigma21 == pytest.approx(6**-0.1)
    t_star = proof.sliding_phase_bound()
    assert float(proof.sliding_phase_time(np.inf)) <= t_star
    assert float(printed.sliding_phase_time(np.inf)) > t_star
    # by integration: an (astronomical) error of 1e10 takes longer than T* under the printed gain
    _, t_printed = rk4_scalar_odes(printed.sliding_phase_error_rate, np.array([1e10]), 1e-3, 1.2 * t_star, 1e-11)
    _, t_proof = rk4_scalar_odes(proof.sliding_phase_error_rate, np.array([1e10]), 1e-3, 1.2 * t_star, 1e-11)
    assert t_printed[0] > t_star >= t_proof[0]
