"""Can the vehicle follow a reference? Speed, acceleration and turn rates against the actuator's reach.

For each group of DOFs the wrench a reference needs is bounded by inertia times its acceleration plus the
damping at its speed (plus the current's speed, against which the vehicle must also push) plus a static
load (``|W - B|`` in heave, the restoring moment in roll and pitch). That need must stay within
``wrench_fraction`` of the actuator's reach in those DOFs (``Actuator.wrench_limits``: what the thrusters
give in one DOF alone), keeping the rest for feedback and disturbances. The speed limits reported are the
steady speeds the damping curve gives at that wrench, ``d_lin v + d_quad v^2 = F``, less the current::

    report = rov_gym.check_feasible(my_trajectory, duration=40.0)
    report.ok, report.ratios   # need / limit per quantity; report.raise_if_infeasible()

Conservative by construction: the horizontal DOFs use the weaker of surge and sway, the heavier inertia
and the stronger damping, as the vehicle's heading relative to the path is not known.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rov_gym import validation
from rov_gym.actuators import Actuator, make_actuator
from rov_gym.kinetics import restoring_forces
from rov_gym.params import VehicleParams, as_vehicle
from rov_gym.references.base import ReferenceFamily, TrajectoryOutput

#: Largest roll or pitch a reference may ask for (rad): away from the Euler singularity, within what the
#: BlueROV2's thrusters can hold against its restoring moment.
MAX_TILT = 0.6


def steady_speed(force: np.ndarray | float, linear: np.ndarray | float, quadratic: np.ndarray | float) -> np.ndarray:
    """The speed ``v >= 0`` at which damping ``d_lin v + d_quad v^2`` balances ``force`` (>= 0)."""
    force, linear, quadratic = np.asarray(force, float), np.asarray(linear, float), np.asarray(quadratic, float)
    return np.where(quadratic > 0, (np.sqrt(linear * linear + 4.0 * quadratic * force) - linear)
                    / (2.0 * np.where(quadratic > 0, quadratic, 1.0)), force / linear)


@dataclass(frozen=True)
class FeasibilityReport:
    """Peaks of a reference against the vehicle's limits; ``ratios[k] = need / limit`` (feasible when all <= 1)."""

    ratios: dict[str, float]
    peaks: dict[str, float] = field(default_factory=dict)
    limits: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return all(r <= 1.0 for r in self.ratios.values())

    def violations(self) -> list[str]:
        """One line per exceeded quantity: its peak, its limit and the ratio."""
        return [f"{k}: {self.peaks[k]:.4g} > {self.limits[k]:.4g} ({self.ratios[k]:.2f} x)"
                for k, r in self.ratios.items() if r > 1.0]

    def raise_if_infeasible(self, what: str = "reference") -> None:
        """``ValueError`` listing every exceeded quantity, unless :attr:`ok`."""
        if not self.ok:
            raise ValueError(f"the {what} asks more than the vehicle can give: " + "; ".join(self.violations()))


def _limits(vehicle: VehicleParams, actuator: Actuator, fraction: float, current: float, wb_margin: float
            ) -> dict[str, float]:
    reach = actuator.wrench_limits * fraction
    d1, d2 = vehicle.linear_damping, vehicle.quadratic_damping
    f_h, f_z = min(reach[0], reach[1]), reach[2] - abs(vehicle.weight - vehicle.buoyancy) - wb_margin
    return {
        "horizontal speed": float(steady_speed(f_h, max(d1[0], d1[1]), max(d2[0], d2[1]))) - current,
        "vertical speed": float(steady_speed(max(f_z, 0.0), d1[2], d2[2])),
        "yaw rate": float(steady_speed(reach[5], d1[5], d2[5])),
        "horizontal wrench": float(f_h), "vertical wrench": float(reach[2]), "yaw moment": float(reach[5]),
        "roll/pitch moment": float(min(reach[3], reach[4])), "tilt": MAX_TILT,
    }


def _needs(p: np.ndarray, v: np.ndarray, a: np.ndarray, vehicle: VehicleParams, current: float, wb_margin: float
           ) -> dict[str, float]:
    """Peaks of the quantities of :func:`_limits` for samples ``(T, 6)``."""
    mass = vehicle.mass_matrix.diagonal()
    d1, d2 = vehicle.linear_damping, vehicle.quadratic_damping
    speed_h, acc_h = np.hypot(v[:, 0], v[:, 1]), np.hypot(a[:, 0], a[:, 1])
    relative = speed_h + current

    def damping(k: int, speed: np.ndarray) -> np.ndarray:
        return d1[k] * speed + d2[k] * speed * speed

    g = restoring_forces(vehicle, np.concatenate([np.zeros((p.shape[0], 3)), p[:, 3:]], axis=1))
    moments = [mass[k] * np.abs(a[:, k]) + damping(k, np.abs(v[:, k])) + np.abs(g[:, k]) for k in (3, 4)]
    return {
        "horizontal speed": float(speed_h.max()), "vertical speed": float(np.abs(v[:, 2]).max()),
        "yaw rate": float(np.abs(v[:, 5]).max()),
        "horizontal wrench": float((max(mass[0], mass[1]) * acc_h + np.maximum(damping(0, relative),
                                                                                damping(1, relative))).max()),
        "vertical wrench": float((mass[2] * np.abs(a[:, 2]) + damping(2, np.abs(v[:, 2]))).max()
                                 + abs(vehicle.weight - vehicle.buoyancy) + wb_margin),
        "yaw moment": float((mass[5] * np.abs(a[:, 5]) + damping(5, np.abs(v[:, 5]))).max()),
        "roll/pitch moment": float(max(m.max() for m in moments)),
        "tilt": float(np.abs(p[:, 3:5]).max()),
    }


def check_feasible(reference: object | TrajectoryOutput, vehicle: VehicleParams | str = "bluerov2",
                   actuator: Actuator | str = "t200", *, duration: float = 40.0, dt: float = 0.05,
                   current_speed: float = 0.375, wrench_fraction: float = 0.5,
                   weight_buoyancy_margin: float = 2.0) -> FeasibilityReport:
    """Check a reference against what ``vehicle`` with ``actuator`` can follow (see the module docstring).

    Args:
        reference: A trajectory (``evaluate(t) -> (p, v, a)``, e.g. a user's class or
            :meth:`ReferenceFamily.member`), or samples ``(p, v, a)`` each ``(..., T, 6)`` (several references
            at once: the report holds the worst over all of them).
        vehicle, actuator: Names or objects (defaults: the ``field`` scenario's).
        duration, dt: The sampled time span ``[0, duration]`` and step (s).
        current_speed: Largest current speed (m/s) the vehicle must also overcome horizontally (``field``: 0.375).
        wrench_fraction: Share of the actuator's reach the reference may use, in ``(0, 1]``.
        weight_buoyancy_margin: Extra ``|W - B|`` (N) of plant randomisation to hold in heave.
    """
    vehicle = as_vehicle(vehicle)
    if isinstance(actuator, str):
        actuator = make_actuator(actuator)
    fraction = validation.real_number(wrench_fraction, "wrench_fraction", minimum=0.0, maximum=1.0,
                                      strict_minimum=True)
    current = validation.real_number(current_speed, "current_speed", minimum=0.0)
    margin = validation.real_number(weight_buoyancy_margin, "weight_buoyancy_margin", minimum=0.0)
    if isinstance(reference, tuple):
        p, v, a = (validation.real_array(x, name) for x, name in zip(reference, ("pose", "velocity", "acceleration"),
                                                                      strict=True))
    elif hasattr(reference, "evaluate"):
        duration = validation.real_number(duration, "duration", minimum=0.0, strict_minimum=True)
        dt = validation.real_number(dt, "dt", minimum=0.0, strict_minimum=True)
        validation.check_size("duration / dt", duration / dt, validation.MAX_EPISODE_STEPS, "samples")
        p, v, a = reference.evaluate(np.arange(int(round(duration / dt)) + 1) * dt)
    else:
        raise TypeError("reference must have evaluate(t) or be samples (p, v, a), got "
                        f"{validation.describe(reference)}")
    for x, name in ((p, "pose"), (v, "velocity"), (a, "acceleration")):
        if x.ndim < 2 or x.shape[-1] != 6 or x.shape != p.shape or not np.isfinite(x).all():
            raise ValueError(f"the reference's {name} must be finite samples of shape (..., T, 6) like the pose's "
                             f"{p.shape}, got shape {x.shape}")
    p, v, a = (x.reshape(-1, 6) for x in (p, v, a))
    limits = _limits(vehicle, actuator, fraction, current, margin)
    peaks = _needs(p, v, a, vehicle, current, margin)
    ratios = {k: (peaks[k] / limits[k] if limits[k] > 0 else np.inf) for k in limits}
    return FeasibilityReport(ratios=ratios, peaks=peaks, limits=limits)


def family_samples(family: ReferenceFamily, params: np.ndarray, dt: float, n_steps: int) -> TrajectoryOutput:
    """The references ``(p, v, a)``, each ``(n_steps + 1, N, 6)``, of a family's parameter rows ``(N, k)`` on the
    grid ``k dt`` (for :func:`check_feasible`, which takes them all at once)."""
    rows = np.atleast_2d(np.asarray(params, dtype=float))
    if family.stateful:
        return family.rollout(rows, dt, n_steps)
    t = np.arange(n_steps + 1) * dt
    n = rows.shape[0]
    flat = family.evaluate(np.tile(rows, (t.size, 1)), np.repeat(t, n))
    return tuple(x.reshape(t.size, n, 6) for x in flat)
