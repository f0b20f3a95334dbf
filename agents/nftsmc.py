"""M2 (nonsingular fast terminal SMC, Ali et al. 2020) and M3 (its predefined-time version, Yu et al. 2022).

Both use the surface ``s = e1 + (1/w) sig(e1)^p + (1/b) sig(e1_dot)^q`` (docs/model.md#m2) and the control

    tau = C_o nu + D_o nu + M_o J^{-1} (-J_dot nu + eta_d_ddot
          - (b/q) |e1_dot|^(1-q) ⊙ (R(s) + e1_dot + (p/w) |e1|^(p-1) ⊙ e1_dot))

which on the nominal plant gives ``s_dot = -R(s)`` wherever ``e1_dot != 0``:

* M2: ``R(s) = k21 s + k22 sign(s)``; Table 3: ``w2, b2, p21, q21, k21, k22 = 3, 3, 1.5, 0.8, 2, 1.5``.
* M3: ``R(s) = (C_v / Tc) (k31 sig(s)^(2 p32 - 1) + k32 sig(s)^(2 q32 - 1))``; Table 3:
  ``w3, b3, p31, q31, k31, k32, p32, q32 = 3, 3, 1.5, 0.8, 1, 1, 0.9, 1.8``, ``Tc = 5`` s.

**Decision (C_v):** the paper's piecewise ``C_v`` is unreadable in the extracted text; M3 uses the
conservative constant ``C_v = 1/2 (1 / (k31 (1 - p32)) + 1 / (k32 (q32 - 1)))`` (:func:`conservative_cv`),
which bounds the reaching time of ``V = s^2`` by ``Tc``: with ``V_dot = -(2 C_v / Tc)(k31 V^p32 + k32 V^q32)``
the time from any ``V0`` is below ``(Tc / (2 C_v)) (1/(k31 (1 - p32)) + 1/(k32 (q32 - 1))) = Tc``.

**Caveats of the paper's values (implemented as published):**

* ``q < 1`` puts the factor ``|e1_dot|^(1 - q)`` in front of all the feedback: where ``e1_dot = 0``
  the controller applies only the feed-forward, so from rest on a set-point with no disturbance it
  never starts moving (any disturbance or reference velocity gets it going). Measured on
  ``paper-example-1`` (from rest, ideal actuator): M2 and M3 never leave the origin in x, y and the
  three angles; in heave the 2 N net buoyancy starts them, and M3's ``sig(s)^(2 q32 - 1)`` term on
  ``|s| ~ 11`` then requests ~4e4 N and exceeds the environment's 20 m/s divergence limit.
* With ``q < 1`` the surface ``s = 0`` gives ``e1_dot = -b^(1/q) sig(e1 + sig(e1)^p / w)^(1/q)``, whose
  exponent ``1/q > 1`` makes the sliding phase only asymptotic: the errors approach zero without a
  finite-time guarantee, and M3's predefined time covers the reaching phase only.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents import _kernels
from agents.base import Controller, as_gain, check_switching, pack_law, sig, switching_function


def conservative_cv(k31: float | np.ndarray, k32: float | np.ndarray, p32: float | np.ndarray,
                    q32: float | np.ndarray) -> np.ndarray:
    """M3's ``C_v = 1/2 (1 / (k31 (1 - p32)) + 1 / (k32 (q32 - 1)))`` (docs/model.md#d5); 5.625 for Table 3."""
    k31, k32 = as_gain(k31, "k31"), as_gain(k32, "k32")
    p32 = as_gain(p32, "p32", minimum=0.5, maximum=1.0)
    q32 = as_gain(q32, "q32", minimum=1.0)
    return 0.5 * (1.0 / (k31 * (1.0 - p32)) + 1.0 / (k32 * (q32 - 1.0)))


class _TerminalSurfaceController(Controller):
    """Shared surface and control law of M2 and M3 (see the module docstring)."""

    def _set_surface(self, w: Any, b: Any, p: Any, q: Any, names: tuple[str, str, str, str]) -> None:
        self._w = as_gain(w, names[0])
        self._b = as_gain(b, names[1])
        self._p = as_gain(p, names[2], minimum=1.0, strict=False)
        self._q = as_gain(q, names[3], maximum=1.0, strict_maximum=False)

    def surface(self, e1: np.ndarray, e1_dot: np.ndarray) -> np.ndarray:
        """``s = e1 + (1/w) sig(e1)^p + (1/b) sig(e1_dot)^q``."""
        return e1 + sig(e1, self._p) / self._w + sig(e1_dot, self._q) / self._b

    def reaching_law(self, s: np.ndarray) -> np.ndarray:
        """``R(s)`` of the designed ``s_dot = -R(s)``."""
        raise NotImplementedError

    def control_terms(self, observation: np.ndarray) -> dict[str, np.ndarray]:
        t = self.tracking_errors(observation)
        e1, e1_dot = t["e1"], t["e1_dot"]
        s = self.surface(e1, e1_dot)
        reach = self.reaching_law(s)
        inner = reach + e1_dot + (self._p / self._w) * np.abs(e1) ** (self._p - 1.0) * e1_dot
        eta_ddot = t["eta_d_ddot"] - (self._b / self._q) * np.abs(e1_dot) ** (1.0 - self._q) * inner
        tau = self.nominal.wrench_for_pose_acceleration(t["eta"], t["nu"], eta_ddot, t["jdot_nu"])
        return {**t, "s": s, "reaching": reach, "eta_ddot_command": eta_ddot, "tau": tau}

    def _surface_gains(self) -> list[np.ndarray]:
        return [self._w, self._b, self._p, self._q]


class NonsingularFastTerminalSMC(_TerminalSurfaceController):
    """M2, nonsingular fast terminal SMC: ``s_dot = -k21 s - k22 sign(s)`` on the nominal plant.

    Args:
        vehicle, dt, tc, action_scale, include_restoring: See :class:`agents.base.Controller`.
        w2, b2: Surface weights (> 0).
        p21: Power of ``e1`` (>= 1; the paper takes > 1).
        q21: Power of ``e1_dot`` (in (0, 1]; the paper takes < 1).
        k21: Linear reaching gain (> 0). k22: Switching gain (>= 0).
        switching, boundary_width: ``"sign"`` (the paper's) or ``"boundary_layer"`` of a width.
    """

    name = "M2"

    def __init__(self, vehicle: Any = None, *, w2: Any = 3.0, b2: Any = 3.0, p21: Any = 1.5, q21: Any = 0.8,
                 k21: Any = 2.0, k22: Any = 1.5, switching: str = "sign", boundary_width: Any = 0.01,
                 **base: Any) -> None:
        super().__init__(vehicle, **base)
        self._set_surface(w2, b2, p21, q21, ("w2", "b2", "p21", "q21"))
        self.k21 = as_gain(k21, "k21")
        self.k22 = as_gain(k22, "k22", strict=False)
        self.switching, self.boundary_width = check_switching(switching, boundary_width)

    w2 = property(lambda self: self._w)
    b2 = property(lambda self: self._b)
    p21 = property(lambda self: self._p)
    q21 = property(lambda self: self._q)

    def config(self) -> dict[str, Any]:
        return {**super().config(), **{k: getattr(self, k).tolist() for k in ("w2", "b2", "p21", "q21", "k21", "k22")},
                "switching": self.switching, "boundary_width": self.boundary_width.tolist()}

    def _law_arguments(self) -> tuple:
        return pack_law(_kernels.LAW_NFTSMC, [*self._surface_gains(), self.k21, self.k22, self.boundary_width],
                        switching=self.switching)

    def reaching_law(self, s: np.ndarray) -> np.ndarray:
        """``k21 s + k22 sign(s)``."""
        return self.k21 * s + self.k22 * switching_function(s, self.switching, self.boundary_width)


class PredefinedTimeNFTSMC(_TerminalSurfaceController):
    """M3, predefined-time NFTSMC: ``s_dot = -(C_v/Tc)(k31 sig(s)^(2p32-1) + k32 sig(s)^(2q32-1))``.

    Args:
        vehicle, dt, tc, action_scale, include_restoring: See :class:`agents.base.Controller`;
            ``tc`` is the predefined reaching time.
        w3, b3, p31, q31: Surface parameters (as M2's).
        k31, k32: Reaching gains (> 0).
        p32: In (0.5, 1) (the paper allows (0, 1); below 0.5 the exponent ``2 p32 - 1`` is negative and
            the law is unbounded at ``s = 0``). q32: > 1.
        cv: ``C_v``; default :func:`conservative_cv` (the Decision), which bounds the reaching time by ``tc``.
    """

    name = "M3"

    def __init__(self, vehicle: Any = None, *, w3: Any = 3.0, b3: Any = 3.0, p31: Any = 1.5, q31: Any = 0.8,
                 k31: Any = 1.0, k32: Any = 1.0, p32: Any = 0.9, q32: Any = 1.8, cv: Any = None,
                 **base: Any) -> None:
        super().__init__(vehicle, **base)
        self._set_surface(w3, b3, p31, q31, ("w3", "b3", "p31", "q31"))
        self.k31 = as_gain(k31, "k31")
        self.k32 = as_gain(k32, "k32")
        self.p32 = as_gain(p32, "p32", minimum=0.5, maximum=1.0)
        self.q32 = as_gain(q32, "q32", minimum=1.0)
        self.cv = conservative_cv(self.k31, self.k32, self.p32, self.q32) if cv is None else as_gain(cv, "cv")

    w3 = property(lambda self: self._w)
    b3 = property(lambda self: self._b)
    p31 = property(lambda self: self._p)
    q31 = property(lambda self: self._q)

    def config(self) -> dict[str, Any]:
        keys = ("w3", "b3", "p31", "q31", "k31", "k32", "p32", "q32", "cv")
        return {**super().config(), **{k: getattr(self, k).tolist() for k in keys}}

    def _law_arguments(self) -> tuple:
        return pack_law(_kernels.LAW_PT_NFTSMC, [*self._surface_gains(), self.cv / self.tc, self.k31, self.k32,
                                                 2.0 * self.p32 - 1.0, 2.0 * self.q32 - 1.0])

    def reaching_law(self, s: np.ndarray) -> np.ndarray:
        """``(C_v / Tc) (k31 sig(s)^(2 p32 - 1) + k32 sig(s)^(2 q32 - 1))``."""
        return (self.cv / self.tc) * (self.k31 * sig(s, 2.0 * self.p32 - 1.0) + self.k32 * sig(s, 2.0 * self.q32 - 1.0))

    def predefined_time(self) -> float:
        """``tc``: the reaching law's predefined time."""
        return float(self.tc)

    def reaching_time_bound(self) -> float:
        """Upper bound on the reaching time of every DOF (s): ``Tc`` with the conservative ``C_v``."""
        return float(np.max(self.tc * conservative_cv(self.k31, self.k32, self.p32, self.q32) / self.cv))
