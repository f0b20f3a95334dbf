"""The predefined-time mathematics of the paper's Lemma 1 (docs/model.md#lemma-1, "M4").

Lemma 1 (Vo et al. 2025): if a positive definite ``V`` satisfies

    V_dot <= -(2 pi ell / Tc) (sigma1 V + sigma2 V^((3 - alpha)/2) + sigma3 V^((1 + alpha)/2))

with ``0 < alpha < 1``, ``sigma1 >= 0``, ``sigma2, sigma3 > 0``, ``sigma1^2 < 4 sigma2 sigma3`` and
``ell = 1 / ((1 - alpha) sqrt(4 sigma2 sigma3 - sigma1^2))``, then ``V`` reaches 0 before ``Tc``.

With ``y = V^((1 - alpha)/2)`` the equality case becomes the Riccati equation
``y_dot = -(1 - alpha) (pi ell / Tc) (sigma2 y^2 + sigma1 y + sigma3)``, which integrates in closed
form. From ``V(0) = V0`` the settling time is

    T(V0) = Tc / (pi ell (1 - alpha)) * (2 / D) * (atan((2 sigma2 y0 + sigma1) / D) - atan(sigma1 / D)),

``D = sqrt(4 sigma2 sigma3 - sigma1^2)``, ``y0 = V0^((1 - alpha)/2)``; its supremum over ``V0`` (the
exact worst case) is ``T* = Tc (1 - (2/pi) atan(sigma1 / D))`` (``2 Tc / 3`` for ``sigma = 1, 1, 1``):
the lemma's bound ``Tc`` is reached only for ``sigma1 = 0``.
"""

from __future__ import annotations

import math

import numpy as np

from rov_gym import validation


def validate_lemma1(alpha: float | None = None, sigma1: float | None = None, sigma2: float | None = None,
                    sigma3: float | None = None, tc: float | None = None, *, tc_name: str = "tc") -> None:
    """Check the conditions of Lemma 1 on the given parameters (``None`` skips a check).

    Raises:
        ValueError: naming the parameter and its allowed range: ``alpha`` in (0, 1),
            ``sigma1 >= 0``, ``sigma2 > 0``, ``sigma3 > 0``, ``sigma1^2 < 4 sigma2 sigma3``, ``tc > 0``.
    """

    def finite(name: str, value: float) -> float:
        return validation.real_number(value, name)

    if alpha is not None:
        a = finite("alpha", alpha)
        if not 0.0 < a < 1.0:
            raise ValueError(f"alpha must lie in the open interval (0, 1) (Lemma 1), got {alpha}")
    if sigma1 is not None and finite("sigma1", sigma1) < 0.0:
        raise ValueError(f"sigma1 must be >= 0 (Lemma 1), got {sigma1}")
    if sigma2 is not None and finite("sigma2", sigma2) <= 0.0:
        raise ValueError(f"sigma2 must be > 0 (Lemma 1), got {sigma2}")
    if sigma3 is not None and finite("sigma3", sigma3) <= 0.0:
        raise ValueError(f"sigma3 must be > 0 (Lemma 1), got {sigma3}")
    if sigma1 is not None and sigma2 is not None and sigma3 is not None:
        s1, s2, s3 = float(sigma1), float(sigma2), float(sigma3)
        if not s1 * s1 < 4.0 * s2 * s3:
            raise ValueError(
                f"sigma1^2 must be < 4 sigma2 sigma3 (Lemma 1), got sigma1^2 = {s1 * s1:g} >= "
                f"4 sigma2 sigma3 = {4.0 * s2 * s3:g} (sigma1={sigma1}, sigma2={sigma2}, sigma3={sigma3})"
            )
    if tc is not None:
        t = finite(tc_name, tc)
        if t <= 0.0:
            raise ValueError(f"{tc_name} (the predefined time) must be > 0 s, got {tc}")


def _discriminant_root(sigma1: float, sigma2: float, sigma3: float) -> float:
    """``D = sqrt(4 sigma2 sigma3 - sigma1^2)`` (conditions checked by the caller)."""
    return math.sqrt(4.0 * sigma2 * sigma3 - sigma1 * sigma1)


def ell(alpha: float, sigma1: float, sigma2: float, sigma3: float) -> float:
    """``ell = 1 / ((1 - alpha) sqrt(4 sigma2 sigma3 - sigma1^2))`` (Lemma 1); validates the conditions."""
    validate_lemma1(alpha, sigma1, sigma2, sigma3)
    return 1.0 / ((1.0 - float(alpha)) * _discriminant_root(float(sigma1), float(sigma2), float(sigma3)))


def lemma1_rate(v: np.ndarray, tc: float, alpha: float, sigma1: float, sigma2: float, sigma3: float) -> np.ndarray:
    """The right-hand side of Lemma 1 taken with equality: ``V_dot(V)``; ``V < 0`` is treated as 0.

    ``-(2 pi ell / Tc) (sigma1 V + sigma2 V^((3 - alpha)/2) + sigma3 V^((1 + alpha)/2))``.
    """
    validate_lemma1(tc=tc)
    gain = 2.0 * math.pi * ell(alpha, sigma1, sigma2, sigma3) / float(tc)
    v = np.maximum(np.asarray(v, dtype=float), 0.0)
    return -gain * (sigma1 * v + sigma2 * v ** ((3.0 - alpha) / 2.0) + sigma3 * v ** ((1.0 + alpha) / 2.0))


def settling_time(v0: np.ndarray | float, tc: float, alpha: float, sigma1: float, sigma2: float, sigma3: float,
                  *, ell_value: float | None = None) -> np.ndarray:
    """Exact time for ``V_dot = -(2 pi ell / Tc)(sigma1 V + sigma2 V^((3-a)/2) + sigma3 V^((1+a)/2))`` to reach 0.

    Args:
        v0: Initial value(s) ``V(0) >= 0``; ``np.inf`` gives the supremum (the worst case).
        tc: The predefined time ``Tc`` (s).
        alpha, sigma1, sigma2, sigma3: Gains of the differential equation.
        ell_value: The ``ell`` in the gain ``2 pi ell / Tc``. Default: ``ell(alpha, sigma1, sigma2,
            sigma3)``, Lemma 1's own; pass another value when the gains differ from the ones ``ell``
            was computed from (e.g. M4's ``sigma21 != sigma2`` on one degree of freedom).

    Returns:
        The settling time(s) (s), same shape as ``v0``.
    """
    validate_lemma1(alpha, sigma1, sigma2, sigma3, tc)
    lv = ell(alpha, sigma1, sigma2, sigma3) if ell_value is None else float(ell_value)
    if not (math.isfinite(lv) and lv > 0):
        raise ValueError(f"ell_value must be finite and > 0, got {ell_value}")
    d = _discriminant_root(sigma1, sigma2, sigma3)
    v0 = np.asarray(v0, dtype=float)
    if np.any(v0 < 0) or np.any(np.isnan(v0)):
        raise ValueError("v0 must be >= 0")
    y0 = v0 ** ((1.0 - alpha) / 2.0)
    with np.errstate(over="ignore"):
        upper = np.arctan((2.0 * sigma2 * y0 + sigma1) / d)
    scale = float(tc) / (math.pi * lv * (1.0 - alpha)) * 2.0 / d
    return scale * (upper - math.atan(sigma1 / d))


def settling_time_bound(tc: float, sigma1: float, sigma2: float, sigma3: float) -> float:
    """``T* = Tc (1 - (2/pi) atan(sigma1 / sqrt(4 sigma2 sigma3 - sigma1^2)))``: Lemma 1's exact worst case.

    The supremum over all initial values of the settling time; it does not depend on ``alpha``.
    ``2 Tc / 3`` for ``sigma1 = sigma2 = sigma3 = 1``; ``Tc`` for ``sigma1 = 0``.
    """
    validate_lemma1(None, sigma1, sigma2, sigma3, tc)
    d = _discriminant_root(float(sigma1), float(sigma2), float(sigma3))
    return float(tc) * (1.0 - (2.0 / math.pi) * math.atan(float(sigma1) / d))


def m4_bound(tcs: float, tcr: float, sigma1: float, sigma2: float, sigma3: float) -> float:
    """``T*(Tcs) + T*(Tcr)``: the bound on the whole M4 loop (reaching phase, then sliding phase).

    Holds while Theorem 3's premise does (fuzzy approximation error below ``chi``), on an actuator
    that never saturates.
    """
    validate_lemma1(tc=tcs, tc_name="tcs")
    validate_lemma1(tc=tcr, tc_name="tcr")
    return settling_time_bound(tcs, sigma1, sigma2, sigma3) + settling_time_bound(tcr, sigma1, sigma2, sigma3)
