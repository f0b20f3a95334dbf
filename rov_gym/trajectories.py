"""Reference trajectories with analytic first and second derivatives (docs/model.md#reference-trajectories).

A trajectory is any object with ``evaluate(t) -> (eta_d, eta_d_dot, eta_d_ddot)``,
each of shape ``t.shape + (6,)``. :class:`FunctionTrajectory` wraps a user's
callable. Bundled: :class:`Helix` (paper Example 2) and :class:`Setpoint`
(paper Example 1).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

TrajectoryOutput = tuple[np.ndarray, np.ndarray, np.ndarray]


@runtime_checkable
class Trajectory(Protocol):
    """Protocol of a reference: pose and its two time derivatives at times ``t``."""

    def evaluate(self, t: np.ndarray) -> TrajectoryOutput: ...


@dataclass(frozen=True)
class Helix:
    """The paper's helix: ``x = 5 + x_sign 5 cos(0.05 t)``, ``y = 5 sin(0.05 t)``, ``z = 0.1 t``,
    ``phi = theta = 0``, ``psi = 2 pi t / 100``.

    ``x_sign = -1`` (default) starts at the origin (docs/model.md#d3); ``+1`` is the
    extracted text read literally.
    """

    radius: float = 5.0
    angular_rate: float = 0.05
    climb_rate: float = 0.1
    yaw_rate: float = 2.0 * np.pi / 100.0
    x_sign: float = -1.0

    def __post_init__(self) -> None:
        if self.x_sign not in (-1.0, 1.0):
            raise ValueError(f"x_sign must be -1 or +1, got {self.x_sign}")

    def evaluate(self, t: np.ndarray) -> TrajectoryOutput:
        t = np.asarray(t, dtype=float)
        a, w, s = self.radius, self.angular_rate, self.x_sign
        c, sn = np.cos(w * t), np.sin(w * t)
        p = np.zeros(t.shape + (6,))
        v = np.zeros(t.shape + (6,))
        acc = np.zeros(t.shape + (6,))
        p[..., 0] = a + s * a * c
        p[..., 1] = a * sn
        p[..., 2] = self.climb_rate * t
        p[..., 5] = self.yaw_rate * t
        v[..., 0] = -s * a * w * sn
        v[..., 1] = a * w * c
        v[..., 2] = self.climb_rate
        v[..., 5] = self.yaw_rate
        acc[..., 0] = -s * a * w * w * c
        acc[..., 1] = -a * w * w * sn
        return p, v, acc


@dataclass(frozen=True)
class Setpoint:
    """A constant pose ``eta*``; derivatives are zero. Paper Example 1: ``[1, 1, 6, 0.5, 0.5, 0.5]``."""

    target: tuple[float, ...] = (1.0, 1.0, 6.0, 0.5, 0.5, 0.5)

    def __post_init__(self) -> None:
        arr = np.asarray(self.target, dtype=float)
        if arr.shape != (6,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"target must be 6 finite values, got {self.target}")

    def evaluate(self, t: np.ndarray) -> TrajectoryOutput:
        t = np.asarray(t, dtype=float)
        p = np.broadcast_to(np.asarray(self.target, dtype=float), t.shape + (6,)).copy()
        return p, np.zeros_like(p), np.zeros_like(p)


@dataclass(frozen=True)
class FunctionTrajectory:
    """Wrap user callables ``f(t) -> (..., 6)`` for the pose and its derivatives.

    Pass ``pose``, ``velocity`` and ``acceleration``; or ``pose`` alone with
    ``velocity=None`` to use central finite differences of step ``fd_step``
    (less accurate; analytic derivatives are preferred).
    """

    pose: Callable[[np.ndarray], np.ndarray]
    velocity: Callable[[np.ndarray], np.ndarray] | None = None
    acceleration: Callable[[np.ndarray], np.ndarray] | None = None
    fd_step: float = 1e-4
    name: str = field(default="user")

    def evaluate(self, t: np.ndarray) -> TrajectoryOutput:
        t = np.asarray(t, dtype=float)
        h = self.fd_step
        p = np.asarray(self.pose(t), dtype=float)
        if p.shape != t.shape + (6,):
            raise ValueError(f"trajectory pose(t) must return shape {t.shape + (6,)}, got {p.shape}")
        if self.velocity is not None:
            v = np.asarray(self.velocity(t), dtype=float)
        else:
            v = (np.asarray(self.pose(t + h)) - np.asarray(self.pose(t - h))) / (2 * h)
        if self.acceleration is not None:
            a = np.asarray(self.acceleration(t), dtype=float)
        elif self.velocity is not None:
            a = (np.asarray(self.velocity(t + h)) - np.asarray(self.velocity(t - h))) / (2 * h)
        else:
            a = (np.asarray(self.pose(t + h)) - 2 * p + np.asarray(self.pose(t - h))) / (h * h)
        return p, v, a


TRAJECTORIES: dict[str, type] = {"helix": Helix, "setpoint": Setpoint}


def make_trajectory(spec: str | Trajectory | Callable[[np.ndarray], np.ndarray], **kwargs: object) -> Trajectory:
    """A trajectory from a name (``"helix"``, ``"setpoint"``), a :class:`Trajectory`, or a pose callable."""
    if isinstance(spec, str):
        if spec not in TRAJECTORIES:
            raise ValueError(f"unknown trajectory {spec!r}; valid names: {sorted(TRAJECTORIES)}")
        return TRAJECTORIES[spec](**kwargs)
    if isinstance(spec, Trajectory):
        return spec
    if callable(spec):
        return FunctionTrajectory(pose=spec, **kwargs)
    raise ValueError(f"trajectory must be a name {sorted(TRAJECTORIES)}, a Trajectory, or a callable, got {spec!r}")
