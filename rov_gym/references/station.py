"""Station keeping with setpoint steps in all six DOF through Fossen's third-order reference model.

Per DOF (Fossen 2021, Handbook, §12.1, with ``zeta = 1``)::

    x_d''' + 3 w x_d'' + 3 w^2 x_d' + w^3 x_d = w^3 r_c,      r_c' = sat_V((r - r_c) / tau_c)

``r`` is the piecewise-constant setpoint (it steps at random times to random poses), ``r_c`` the command
the model follows. The model's transfer function ``w^3 / (s + w)^3`` has a positive impulse response of unit
integral, which gives the two properties the family promises without clipping the model's own states
(clipping them, as a saturation element inside the model does, winds up and can overshoot):

* no overshoot: ``r_c`` moves monotonically towards ``r`` and never passes it (a rate-limited first-order
  lag), and a positive impulse response maps a monotone bounded input to a monotone output within it;
* speed limit: ``x_d' = h * r_c'`` with ``|r_c'| <= V``, hence ``|x_d'| <= V`` (the saturation acts on the
  command's rate);
* acceleration limit: ``x_d'' = h * dr_c'``, so ``|x_d''| <= max(h) TV(r_c') = (2/e^2) w V`` per monotone
  stretch of ``r_c'``; the ranges require ``2 (2/e^2) w V <= a_max`` (a reversal doubles the variation).

The state ``[r_c, x_d, x_d', x_d'']`` ``(N, 4, 6)`` is integrated with the plant, one RK4 step per control
period with the setpoint held over the step, starting at rest at the origin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from rov_gym import validation
from rov_gym.references.base import FamilyRanges, ReferenceFamily, TrajectoryOutput, bounded

#: ``max_t h(t)`` of ``h = w^3 t^2 e^{-w t} / 2`` per unit ``w``: ``2 / e^2``.
IMPULSE_PEAK = 2.0 * np.exp(-2.0)


@dataclass(frozen=True)
class StationRanges(FamilyRanges):
    """``n_steps`` setpoint steps, the first at ``first_step`` (s), then every ``gap`` (s); each to a pose with
    ``|x|, |y|, |z| <= position`` (m), ``|phi|, |theta| <= tilt`` and ``|psi| <= yaw`` (rad) about the origin.
    The reference model: bandwidth ``omega`` (rad/s), command time constant ``tau_c`` (s), speed limits
    ``speed`` (m/s) and ``angular_speed`` (rad/s), acceleration limits ``acceleration`` (m/s²) and
    ``angular_acceleration`` (rad/s²), which must hold ``2 (2/e²) omega_max V <= a_max``."""

    first_step: tuple[float, float] = bounded((2.0, 6.0), 0.0, 1e4, "s")
    gap: tuple[float, float] = bounded((7.0, 12.0), 0.1, 1e4, "s")
    position: tuple[float, float] = bounded((0.0, 2.0), 0.0, 100.0, "m")
    tilt: tuple[float, float] = bounded((0.0, 0.15), 0.0, 0.6, "rad")
    yaw: tuple[float, float] = bounded((0.0, np.pi / 2), 0.0, np.pi, "rad")
    omega: tuple[float, float] = bounded((0.5, 1.0), 0.01, 10.0, "rad/s")
    tau_c: tuple[float, float] = bounded((0.5, 0.5), 0.01, 100.0, "s")
    speed: tuple[float, float] = bounded((0.4, 0.4), 0.01, 5.0, "m/s")
    angular_speed: tuple[float, float] = bounded((0.3, 0.3), 0.01, 5.0, "rad/s")
    acceleration: float = 0.25
    angular_acceleration: float = 0.2
    n_steps: int = 4

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "n_steps", validation.integer(self.n_steps, "n_steps", minimum=1, maximum=100))
        for key, speed in (("acceleration", "speed"), ("angular_acceleration", "angular_speed")):
            limit = validation.real_number(getattr(self, key), key, minimum=0.0, strict_minimum=True)
            object.__setattr__(self, key, limit)
            bound = 2.0 * IMPULSE_PEAK * self.omega[1] * getattr(self, speed)[1]
            if bound > limit:
                raise ValueError(f"{key} must be >= 2 (2/e^2) omega_max {speed}_max = {bound:.4g} (omega "
                                 f"{self.omega}, {speed} {getattr(self, speed)}), got {limit:g}: lower omega or "
                                 f"{speed}, or raise {key}")


class StationKeepingFamily(ReferenceFamily):
    """Setpoint steps smoothed by the reference model (see the module docstring and :class:`StationRanges`).

    Row layout (``K = n_steps``): ``omega, tau_c, speed, angular_speed``, ``K`` step times, ``K`` poses (6 each).
    """

    name = "station"
    ranges_type = StationRanges
    stateful = True

    @property
    def param_names(self) -> tuple[str, ...]:  # type: ignore[override]
        k = self.ranges.n_steps
        return (("omega", "tau_c", "speed", "angular_speed") + tuple(f"t{j}" for j in range(k))
                + tuple(f"r{j}_{d}" for j in range(k) for d in range(6)))

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        r, k = self.ranges, self.ranges.n_steps
        head = [r.uniform(rng, "omega"), r.uniform(rng, "tau_c"), r.uniform(rng, "speed"),
                r.uniform(rng, "angular_speed")]
        times = [r.uniform(rng, "first_step")]
        for _ in range(k - 1):
            times.append(times[-1] + r.uniform(rng, "gap"))
        poses = []
        for _ in range(k):
            limits = [r.uniform(rng, "position")] * 3 + [r.uniform(rng, "tilt")] * 2 + [r.uniform(rng, "yaw")]
            poses.extend(rng.uniform(-1.0, 1.0, 6) * np.array(limits))
        return np.array(head + times + poses)

    # ---------------------------------------------------------------- the model's state
    def initial_state(self, n: int) -> np.ndarray:
        """``[r_c, x_d, x_d', x_d'']`` ``(n, 4, 6)`` at rest at the origin."""
        return np.zeros((n, 4, 6))

    def advance(self, params: np.ndarray, state: np.ndarray, t: np.ndarray, dt: float) -> np.ndarray:
        """The state one control period ``dt`` after ``state`` at times ``t`` (RK4, the setpoint at ``t`` held)."""
        out = np.empty_like(state)
        _advance_model(np.ascontiguousarray(params), np.ascontiguousarray(state), np.ascontiguousarray(t, dtype=float),
                       float(dt), self.ranges.n_steps, out)
        return out

    @staticmethod
    def output(state: np.ndarray) -> TrajectoryOutput:
        """``(eta_d, eta_d_dot, eta_d_ddot)`` of a model state."""
        return state[:, 1], state[:, 2], state[:, 3]

    def evaluate(self, params: np.ndarray, t: np.ndarray) -> TrajectoryOutput:
        raise TypeError("the station family integrates its state with the plant; use rollout(params, dt, n_steps)")

    def rollout(self, params: np.ndarray, dt: float, n_steps: int) -> TrajectoryOutput:
        """``(eta_d, eta_d_dot, eta_d_ddot)`` ``(n_steps + 1, N, 6)`` on the grid ``k dt`` (what an episode sees)."""
        params = np.atleast_2d(np.asarray(params, dtype=float))
        state = self.initial_state(params.shape[0])
        out = np.empty((3, n_steps + 1, params.shape[0], 6))
        for k in range(n_steps + 1):
            out[:, k] = self.output(state)
            state = self.advance(params, state, np.full(params.shape[0], k * dt), dt)
        return out[0], out[1], out[2]


@nb.njit(inline="always", cache=True, fastmath=False, error_model="numpy")
def _rate(r: float, inv_tau: float, limit: float, w: float, rc: float, x: float, v: float, a: float
          ) -> tuple[float, float, float, float]:
    """``d/dt [r_c, x, v, a]`` of one DOF with the setpoint ``r`` held."""
    return (min(max((r - rc) * inv_tau, -limit), limit), v, a, w * w * w * (rc - x) - 3.0 * w * w * v - 3.0 * w * a)


@nb.njit(cache=True, fastmath=False, error_model="numpy")
def _advance_model(params, state, t, dt, k, out):  # pragma: no cover - compiled
    """One RK4 step of every row's reference model (DOFs are independent: one scalar RK4 per DOF)."""
    for i in range(state.shape[0]):
        w, inv_tau = params[i, 0], 1.0 / params[i, 1]
        taken = 0
        for j in range(k):
            if params[i, 4 + j] <= t[i]:
                taken += 1
        for d in range(6):
            r = 0.0 if taken == 0 else params[i, 4 + k + 6 * (taken - 1) + d]
            limit = params[i, 2] if d < 3 else params[i, 3]
            x0, x1, x2, x3 = state[i, 0, d], state[i, 1, d], state[i, 2, d], state[i, 3, d]
            a0, a1, a2, a3 = _rate(r, inv_tau, limit, w, x0, x1, x2, x3)
            b0, b1, b2, b3 = _rate(r, inv_tau, limit, w, x0 + 0.5 * dt * a0, x1 + 0.5 * dt * a1, x2 + 0.5 * dt * a2,
                                   x3 + 0.5 * dt * a3)
            c0, c1, c2, c3 = _rate(r, inv_tau, limit, w, x0 + 0.5 * dt * b0, x1 + 0.5 * dt * b1, x2 + 0.5 * dt * b2,
                                   x3 + 0.5 * dt * b3)
            d0, d1, d2, d3 = _rate(r, inv_tau, limit, w, x0 + dt * c0, x1 + dt * c1, x2 + dt * c2, x3 + dt * c3)
            out[i, 0, d] = x0 + dt / 6.0 * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
            out[i, 1, d] = x1 + dt / 6.0 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
            out[i, 2, d] = x2 + dt / 6.0 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
            out[i, 3, d] = x3 + dt / 6.0 * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
