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

    def setpoint(self, params: np.ndarray, t: np.ndarray) -> np.ndarray:
        """The setpoint ``r`` ``(N, 6)`` at times ``t``: the last pose stepped to by ``t`` (origin before)."""
        k = self.ranges.n_steps
        j = (params[:, 4:4 + k] <= t[:, None]).sum(axis=1)  # steps taken by t
        n = params.shape[0]
        pose = params[:, 4 + k:].reshape(n, k, 6)[np.arange(n), np.maximum(j - 1, 0)]
        return np.where((j > 0)[:, None], pose, 0.0)

    @staticmethod
    def _rate(gains: tuple[np.ndarray, ...], r: np.ndarray, x: np.ndarray) -> np.ndarray:
        """``d/dt [r_c, x, v, a]`` with the setpoint ``r`` held; ``gains = (w^3, 3 w^2, 3 w, 1/tau_c, V)``."""
        w3, w2, w1, inv_tau, limit = gains
        rc, pos, vel, acc = x[:, 0], x[:, 1], x[:, 2], x[:, 3]
        out = np.empty_like(x)
        out[:, 0] = np.clip((r - rc) * inv_tau, -limit, limit)
        out[:, 1], out[:, 2] = vel, acc
        out[:, 3] = w3 * (rc - pos) - w2 * vel - w1 * acc
        return out

    def advance(self, params: np.ndarray, state: np.ndarray, t: np.ndarray, dt: float) -> np.ndarray:
        """The state one control period ``dt`` after ``state`` at times ``t`` (RK4, the setpoint at ``t`` held)."""
        r = self.setpoint(params, t)
        w, inv_tau = params[:, 0, None], 1.0 / params[:, 1, None]
        limit = np.empty_like(r)
        limit[:, :3], limit[:, 3:] = params[:, 2, None], params[:, 3, None]
        gains = (w * w * w, 3.0 * w * w, 3.0 * w, inv_tau, limit)
        k1 = self._rate(gains, r, state)
        k2 = self._rate(gains, r, state + 0.5 * dt * k1)
        k3 = self._rate(gains, r, state + 0.5 * dt * k2)
        k4 = self._rate(gains, r, state + dt * k3)
        return state + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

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
