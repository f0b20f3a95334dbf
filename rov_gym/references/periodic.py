"""Closed-form families: the helix, the lemniscate of Gerono in a rotated plane, and the 3-D Lissajous curve.

Each is a function of time alone given its parameter row, so its derivatives are the textbook ones
(tested against finite differences in ``tests/test_reference_suite.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rov_gym.references.base import FamilyRanges, ReferenceFamily, TrajectoryOutput, bounded, rotate_xy, zeros6

#: The helix's yaw modes, coded in its parameter row by their index.
YAW_MODES = ("rate", "path", "fixed")
HEADING = (-np.pi / 4, np.pi / 4)


@dataclass(frozen=True)
class HelixRanges(FamilyRanges):
    """Helix: circle of ``radius`` (m) at ``angular_rate`` (rad/s), ``climb_rate`` (m/s, + down), turning
    left or right (``directions``), starting along ``heading`` (rad). Yaw: ``yaw_modes`` drawn from
    ``"rate"`` (``psi = heading + yaw_rate t``), ``"path"`` (along the circle's tangent) and ``"fixed"``."""

    radius: tuple[float, float] = bounded((3.0, 7.0), 0.1, 100.0, "m")
    angular_rate: tuple[float, float] = bounded((0.04, 0.08), 0.0, 1.0, "rad/s")
    climb_rate: tuple[float, float] = bounded((-0.12, 0.12), -1.0, 1.0, "m/s")
    yaw_rate: tuple[float, float] = bounded((-0.08, 0.08), -1.0, 1.0, "rad/s")
    heading: tuple[float, float] = bounded(HEADING, -np.pi, np.pi, "rad")
    directions: tuple[int, ...] = (-1, 1)
    yaw_modes: tuple[str, ...] = YAW_MODES

    def __post_init__(self) -> None:
        super().__post_init__()
        dirs = tuple(self.directions)
        if not dirs or any(d not in (-1, 1) for d in dirs):
            raise ValueError(f"directions must be a non-empty tuple of -1 (right) and +1 (left), got {dirs!r}")
        modes = tuple(self.yaw_modes)
        if not modes or any(m not in YAW_MODES for m in modes):
            raise ValueError(f"yaw_modes must be a non-empty tuple from {YAW_MODES}, got {modes!r}")
        object.__setattr__(self, "directions", dirs)
        object.__setattr__(self, "yaw_modes", modes)


class HelixFamily(ReferenceFamily):
    """``x' = r sin(w t)``, ``y' = d r (1 - cos(w t))`` rotated by the heading, ``z = c t``; yaw by mode."""

    name = "helix-family"
    ranges_type = HelixRanges
    param_names = ("radius", "angular_rate", "climb_rate", "direction", "yaw_mode", "yaw_rate", "heading")

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        r = self.ranges
        row = [r.uniform(rng, "radius"), r.uniform(rng, "angular_rate"), r.uniform(rng, "climb_rate"),
               float(r.directions[rng.integers(len(r.directions))]),
               float(YAW_MODES.index(r.yaw_modes[rng.integers(len(r.yaw_modes))])),
               r.uniform(rng, "yaw_rate"), r.uniform(rng, "heading")]
        return np.array(row)

    def evaluate(self, params: np.ndarray, t: np.ndarray) -> TrajectoryOutput:
        radius, w, climb, d, mode, yaw_rate, heading = params.T
        p, v, a = zeros6(t.shape[0])
        th = w * t
        c, s = np.cos(th), np.sin(th)
        p[:, 0], p[:, 1] = rotate_xy(heading, radius * s, d * radius * (1.0 - c))
        v[:, 0], v[:, 1] = rotate_xy(heading, radius * w * c, d * radius * w * s)
        a[:, 0], a[:, 1] = rotate_xy(heading, -radius * w * w * s, d * radius * w * w * c)
        p[:, 2], v[:, 2] = climb * t, climb
        # yaw: constant rate, along the tangent (which turns at d w), or fixed
        rate = np.where(mode == 0, yaw_rate, np.where(mode == 1, d * w, 0.0))
        p[:, 5], v[:, 5] = heading + rate * t, rate
        return p, v, a


@dataclass(frozen=True)
class LemniscateRanges(FamilyRanges):
    """Lemniscate of Gerono ``u = A sin(w t)``, ``v = (B/2) sin(2 w t)`` (m), spun by ``spin`` in its plane,
    the plane tilted by ``tilt`` about its u axis and turned by ``azimuth`` (rad); yaw ``yaw0 + yaw_rate t``."""

    amplitude_u: tuple[float, float] = bounded((3.0, 6.0), 0.1, 100.0, "m")
    amplitude_v: tuple[float, float] = bounded((2.0, 5.0), 0.1, 100.0, "m")
    angular_rate: tuple[float, float] = bounded((0.04, 0.07), 0.0, 1.0, "rad/s")
    spin: tuple[float, float] = bounded((-np.pi, np.pi), -np.pi, np.pi, "rad")
    tilt: tuple[float, float] = bounded((-0.4, 0.4), -np.pi / 2, np.pi / 2, "rad")
    azimuth: tuple[float, float] = bounded((-np.pi, np.pi), -np.pi, np.pi, "rad")
    yaw0: tuple[float, float] = bounded(HEADING, -np.pi, np.pi, "rad")
    yaw_rate: tuple[float, float] = bounded((-0.05, 0.05), -1.0, 1.0, "rad/s")


class LemniscateFamily(ReferenceFamily):
    """A figure-eight through the origin in a random plane and orientation (see :class:`LemniscateRanges`)."""

    name = "lemniscate"
    ranges_type = LemniscateRanges
    param_names = ("amplitude_u", "amplitude_v", "angular_rate", "spin", "tilt", "azimuth", "yaw0", "yaw_rate")

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        return np.array([self.ranges.uniform(rng, k) for k in self.param_names])

    def evaluate(self, params: np.ndarray, t: np.ndarray) -> TrajectoryOutput:
        au, av, w, spin, tilt, azimuth, yaw0, yaw_rate = params.T
        out = zeros6(t.shape[0])
        s1, c1 = np.sin(w * t), np.cos(w * t)
        s2, c2 = np.sin(2 * w * t), np.cos(2 * w * t)
        plane = ((au * s1, 0.5 * av * s2), (au * w * c1, av * w * c2), (-au * w * w * s1, -2.0 * av * w * w * s2))
        ct, st = np.cos(tilt), np.sin(tilt)
        for arr, (u, vv) in zip(out, plane, strict=True):  # the same linear map on pose, velocity, acceleration
            u1, v1 = rotate_xy(spin, u, vv)
            arr[:, 0], arr[:, 1] = rotate_xy(azimuth, u1, v1 * ct)
            arr[:, 2] = v1 * st
        p, v, _ = out
        p[:, 5], v[:, 5] = yaw0 + yaw_rate * t, yaw_rate
        return out


@dataclass(frozen=True)
class LissajousRanges(FamilyRanges):
    """``q_i = A_i (sin(a_i t + delta_i) - sin delta_i)`` for x, y, z and yaw (m, rad; rates in rad/s)."""

    amplitude_xy: tuple[float, float] = bounded((2.0, 5.0), 0.0, 100.0, "m")
    amplitude_z: tuple[float, float] = bounded((0.5, 2.0), 0.0, 100.0, "m")
    amplitude_yaw: tuple[float, float] = bounded((0.0, 0.6), 0.0, np.pi, "rad")
    rate_xy: tuple[float, float] = bounded((0.03, 0.09), 0.0, 1.0, "rad/s")
    rate_z: tuple[float, float] = bounded((0.03, 0.09), 0.0, 1.0, "rad/s")
    rate_yaw: tuple[float, float] = bounded((0.03, 0.12), 0.0, 1.0, "rad/s")
    phase: tuple[float, float] = bounded((-np.pi, np.pi), -np.pi, np.pi, "rad")


#: The DOFs a Lissajous curve moves: x, y, z, yaw.
_LISSAJOUS_DOFS = (0, 1, 2, 5)


class LissajousFamily(ReferenceFamily):
    """A 3-D Lissajous curve with a Lissajous yaw, through the origin at ``t = 0``."""

    name = "lissajous"
    ranges_type = LissajousRanges
    param_names = ("A_x", "A_y", "A_z", "A_yaw", "a_x", "a_y", "a_z", "a_yaw",
                   "delta_x", "delta_y", "delta_z", "delta_yaw")

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        r = self.ranges
        amps = [r.uniform(rng, "amplitude_xy"), r.uniform(rng, "amplitude_xy"), r.uniform(rng, "amplitude_z"),
                r.uniform(rng, "amplitude_yaw")]
        rates = [r.uniform(rng, "rate_xy"), r.uniform(rng, "rate_xy"), r.uniform(rng, "rate_z"),
                 r.uniform(rng, "rate_yaw")]
        return np.array(amps + rates + [r.uniform(rng, "phase") for _ in range(4)])

    def evaluate(self, params: np.ndarray, t: np.ndarray) -> TrajectoryOutput:
        p, v, a = zeros6(t.shape[0])
        for k, dof in enumerate(_LISSAJOUS_DOFS):
            amp, rate, phase = params[:, k], params[:, 4 + k], params[:, 8 + k]
            arg = rate * t + phase
            s = np.sin(arg)
            p[:, dof] = amp * (s - np.sin(phase))
            v[:, dof] = amp * rate * np.cos(arg)
            a[:, dof] = -amp * rate * rate * s
        return p, v, a
