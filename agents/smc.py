"""M1: conventional sliding-mode control (von Benzon et al. 2022; the paper's §5.1), docs/model.md#m1.

    s   = k10 e1 + e1_dot
    tau = C_o nu + D_o nu + M_o J^{-1} (-J_dot nu + eta_d_ddot - k10 e1_dot - k11 s - k12 sign(s))

On the nominal plant this gives ``s_dot = -k11 s - k12 sign(s)``. Table 3: ``k10, k11, k12 = 2, 2, 1.5``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents import _kernels
from agents.base import Controller, as_gain, check_switching, pack_law, switching_function


class SlidingModeController(Controller):
    """M1, conventional SMC with a linear surface.

    Args:
        vehicle, dt, tc, action_scale, include_restoring: See :class:`agents.base.Controller`.
        k10: Surface slope (> 0), scalar or per DOF.
        k11: Linear reaching gain (> 0).
        k12: Switching gain (>= 0).
        switching: ``"sign"`` (the paper's) or ``"boundary_layer"`` (``sat(s / boundary_width)``).
        boundary_width: Width of the boundary layer (> 0), used with ``"boundary_layer"``.
    """

    name = "M1"

    def __init__(self, vehicle: Any = None, *, k10: float | np.ndarray = 2.0, k11: float | np.ndarray = 2.0,
                 k12: float | np.ndarray = 1.5, switching: str = "sign", boundary_width: float | np.ndarray = 0.01,
                 **base: Any) -> None:
        super().__init__(vehicle, **base)
        self.k10 = as_gain(k10, "k10")
        self.k11 = as_gain(k11, "k11")
        self.k12 = as_gain(k12, "k12", strict=False)
        self.switching, self.boundary_width = check_switching(switching, boundary_width)

    def config(self) -> dict[str, Any]:
        return {**super().config(), "k10": self.k10.tolist(), "k11": self.k11.tolist(), "k12": self.k12.tolist(),
                "switching": self.switching, "boundary_width": self.boundary_width.tolist()}

    def surface(self, e1: np.ndarray, e1_dot: np.ndarray) -> np.ndarray:
        """``s = k10 e1 + e1_dot``."""
        return self.k10 * e1 + e1_dot

    def reaching_law(self, s: np.ndarray) -> np.ndarray:
        """The designed ``s_dot = -(k11 s + k12 sign(s))``; returns ``k11 s + k12 sign(s)``."""
        return self.k11 * s + self.k12 * switching_function(s, self.switching, self.boundary_width)

    def control_terms(self, observation: np.ndarray) -> dict[str, np.ndarray]:
        t = self.tracking_errors(observation)
        s = self.surface(t["e1"], t["e1_dot"])
        reach = self.reaching_law(s)
        eta_ddot = t["eta_d_ddot"] - self.k10 * t["e1_dot"] - reach
        tau = self.nominal.wrench_for_pose_acceleration(t["eta"], t["nu"], eta_ddot, t["jdot_nu"])
        return {**t, "s": s, "reaching": reach, "eta_ddot_command": eta_ddot, "tau": tau}

    def _law_arguments(self) -> tuple:
        return pack_law(_kernels.LAW_SMC, [self.k10, self.k11, self.k12, self.boundary_width],
                        switching=self.switching)
