"""Actuator models: from a requested body wrench to thruster commands and the applied wrench.

Three models (docs/model.md#actuators):

* ``ideal``  -- the request is applied directly, clipped to a per-DOF box.
* ``benzon`` -- von Benzon et al.'s BlueROV2 simulator: 8 thrusters (Heavy layout),
  pseudo-inverse allocation, ±30 N per thruster, third-order thruster dynamics
  ``K(s) = (6136 s + 108700) / (s^3 + 89 s^2 + 9258 s + 108700)``.
* ``t200``   -- same layout, thrust in [-40, +50] N, first-order lag of 0.05 s.

Each model is a per-thruster linear SISO system ``(A, B, C, D)`` in controllable
canonical form whose state is integrated together with the vehicle (see
:mod:`rov_gym._kernels`); the ideal model has order 0 (``y = u``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rov_gym import validation

#: BlueROV2 Heavy thruster allocation (rows X, Y, Z, K, M, N; columns T1..T8), docs/model.md#actuators.
HEAVY_ALLOCATION = np.array([
    [0.7071, 0.7071, -0.7071, -0.7071, 0.0, 0.0, 0.0, 0.0],
    [-0.7071, 0.7071, -0.7071, 0.7071, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 0.0, -1.0, -1.0, -1.0, -1.0],
    [0.0601, -0.0601, 0.0601, -0.0601, -0.218, 0.218, -0.218, 0.218],
    [0.0601, 0.0601, -0.0601, -0.0601, 0.12, 0.12, -0.12, -0.12],
    [-0.1888, 0.1888, 0.1888, -0.1888, 0.0, 0.0, 0.0, 0.0],
])


def transfer_function_to_state_space(num: list[float], den: list[float]) -> tuple[np.ndarray, ...]:
    """Controllable canonical form ``(A, B, C, D)`` of a strictly proper or proper SISO transfer function."""
    den = np.asarray(den, dtype=float)
    num = np.asarray(num, dtype=float)
    if den[0] == 0:
        raise ValueError("den: leading coefficient must be non-zero")
    num, den = num / den[0], den / den[0]
    n = len(den) - 1
    num = np.concatenate([np.zeros(n + 1 - len(num)), num])
    d = num[0]
    b = num[1:] - d * den[1:]  # strictly proper remainder, highest power first
    A = np.zeros((n, n))
    A[:-1, 1:] = np.eye(n - 1)
    A[-1, :] = -den[1:][::-1]
    B = np.zeros(n)
    B[-1] = 1.0
    C = b[::-1].copy()
    return A, B, C, float(d)


@dataclass(frozen=True)
class Actuator:
    """A thruster set (or the ideal wrench source) with its limits and dynamics.

    Attributes:
        name: ``"ideal"``, ``"benzon"`` or ``"t200"``.
        allocation: ``(6, n)`` map from actuator outputs to the body wrench.
        u_min, u_max: Per-actuator limits ``(n,)`` (N for thrusters, N or N·m for ideal).
        A, B, C, D: Per-actuator SISO dynamics; ``A`` is ``(k, k)`` (k = 0: none).
    """

    name: str
    allocation: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: float

    @property
    def n_actuators(self) -> int:
        return self.allocation.shape[1]

    @property
    def order(self) -> int:
        return self.A.shape[0]

    @property
    def n_states(self) -> int:
        return self.n_actuators * self.order

    @property
    def pseudo_inverse(self) -> np.ndarray:
        return np.linalg.pinv(self.allocation)

    @property
    def wrench_limits(self) -> np.ndarray:
        """Largest |wrench| reachable in each DOF alone through this allocation, ``(6,)`` (the action scale).

        For thrusters: the pseudo-inverse maps a pure wrench ``s e_i`` to commands ``s P[:, i]``;
        the largest ``s`` keeping every command within the weaker side of its limits (so that
        ``+a`` and ``-a`` are both reachable) is ``min_j ulim_j / |P[j, i]|``.
        """
        if self.name == "ideal":
            return self.u_max.copy()
        ulim = np.minimum(np.abs(self.u_min), np.abs(self.u_max))
        P = np.abs(self.pseudo_inverse)
        with np.errstate(divide="ignore"):
            reach = np.where(P > 1e-12, ulim[:, None] / P, np.inf)
        return reach.min(axis=0)

    def command(self, tau_request: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Saturated thruster commands ``(N, n)`` for requested wrenches ``(N, 6)``, and saturation flags ``(N,)``."""
        if self.name == "ideal":
            u = tau_request
        else:
            u = tau_request @ self.pseudo_inverse_T
        sat = np.any((u > self.u_max) | (u < self.u_min), axis=-1)
        return np.clip(u, self.u_min, self.u_max), sat

    def output(self, act_state: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Applied wrench ``(N, 6)`` from the actuator states ``(N, n*k)`` and commands ``(N, n)``."""
        y = self.D * u
        if self.order:
            y = y + act_state.reshape(u.shape[0], self.n_actuators, self.order) @ self.C
        return y @ self.allocation.T

    def steady_state(self, u: np.ndarray) -> np.ndarray:
        """Actuator states ``(N, n*k)`` at rest with output equal to ``u`` (used at reset)."""
        if not self.order:
            return np.zeros((u.shape[0], 0))
        # x = -A^-1 B u at equilibrium.
        x_unit = -np.linalg.solve(self.A, self.B)
        return (u[..., None] * x_unit).reshape(u.shape[0], -1)

    def __post_init__(self) -> None:
        object.__setattr__(self, "pseudo_inverse_T", np.ascontiguousarray(np.linalg.pinv(self.allocation).T))


def make_actuator(name: str, *, wrench_limit: np.ndarray | float | None = None) -> Actuator:
    """Build a named actuator model.

    Args:
        name: One of :data:`ACTUATORS`.
        wrench_limit: ``ideal`` only: the per-DOF box ``|tau_i| <= limit_i`` (N, N·m);
            default ``[200, 200, 200, 50, 50, 50]``.
    """
    if name == "ideal":
        lim = validation.finite_vector([200.0, 200.0, 200.0, 50.0, 50.0, 50.0] if wrench_limit is None else
                                       wrench_limit, "wrench_limit", 6, broadcast_scalar=True, minimum=0.0,
                                       strict_minimum=True)
        return Actuator("ideal", np.eye(6), -lim.copy(), lim.copy(), np.zeros((0, 0)), np.zeros(0), np.zeros(0), 1.0)
    if wrench_limit is not None:
        raise ValueError(f"wrench_limit applies only to the 'ideal' actuator, not {name!r}")
    if name == "benzon":
        A, B, C, D = transfer_function_to_state_space([6136.0, 108700.0], [1.0, 89.0, 9258.0, 108700.0])
        return Actuator("benzon", HEAVY_ALLOCATION.copy(), np.full(8, -30.0), np.full(8, 30.0), A, B, C, D)
    if name == "t200":
        A, B, C, D = transfer_function_to_state_space([1.0], [0.05, 1.0])
        return Actuator("t200", HEAVY_ALLOCATION.copy(), np.full(8, -40.0), np.full(8, 50.0), A, B, C, D)
    raise ValueError(f"unknown actuator {name!r}; valid names: {list(ACTUATORS)}")


ACTUATORS = ("ideal", "benzon", "t200")
