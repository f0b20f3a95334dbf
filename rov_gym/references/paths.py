"""Piecewise families: waypoint transits and lawnmower surveys, at least C² in pose (yaw included).

* Waypoints: each leg first turns on the spot to the leg's heading, then moves along a straight line;
  both phases are minimum-jerk (quintic) in time, with zero velocity and acceleration at every join.
  The yaw is the path's heading during the transit, ``atan2(dy, dx)`` of the leg, unwrapped; it turns
  while the vehicle holds position, so it never depends on a zero-speed tangent.
* Survey: straight legs at constant speed and depth joined by turns whose along- and across-track
  polynomials (degree 6 and 7) match position, velocity, acceleration and jerk at both ends; the speed
  in a turn stays within [0.89, 1] of the leg speed, so the yaw along the path ``atan2(dy, dx)`` is
  defined everywhere and twice continuously differentiable (analytic derivatives from the jerk).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rov_gym import validation
from rov_gym.references.base import FamilyRanges, ReferenceFamily, TrajectoryOutput, bounded, zeros6
from rov_gym.references.periodic import HEADING

#: Peak speed of the minimum-jerk step s(u) = 10u^3 - 15u^4 + 6u^5, per unit step and unit time.
MIN_JERK_PEAK = 1.875


def min_jerk(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``s(u) = 10u^3 - 15u^4 + 6u^5`` and its first two derivatives (zero velocity and acceleration at 0 and 1)."""
    return (u * u * u * (10.0 + u * (-15.0 + 6.0 * u)), 30.0 * u * u * (1.0 - u) ** 2,
            60.0 * u * (1.0 - u) * (1.0 - 2.0 * u))


@dataclass(frozen=True)
class WaypointRanges(FamilyRanges):
    """``n_legs`` legs of horizontal ``distance`` (m) and ``depth_change`` (m), each turning by ``turn`` (rad)
    from the last heading (the first from ``psi = 0``, by ``first_heading``), at peak ``speed`` (m/s) and peak
    ``yaw_rate`` (rad/s) of the minimum-jerk profiles; the vehicle holds the last waypoint afterwards."""

    distance: tuple[float, float] = bounded((2.0, 5.0), 0.0, 1000.0, "m")
    depth_change: tuple[float, float] = bounded((-1.0, 1.0), -100.0, 100.0, "m")
    turn: tuple[float, float] = bounded((-2.0, 2.0), -np.pi, np.pi, "rad")
    first_heading: tuple[float, float] = bounded(HEADING, -np.pi, np.pi, "rad")
    speed: tuple[float, float] = bounded((0.3, 0.5), 0.01, 5.0, "m/s")
    yaw_rate: tuple[float, float] = bounded((0.15, 0.3), 0.01, 2.0, "rad/s")
    n_legs: int = 4

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "n_legs", validation.integer(self.n_legs, "n_legs", minimum=1, maximum=100))


#: Shortest turn phase (s), also for a leg that does not turn.
MIN_TURN_TIME = 1.0


class WaypointFamily(ReferenceFamily):
    """Random waypoint transits (see the module docstring and :class:`WaypointRanges`).

    Row layout (``K = n_legs``): ``2K + 1`` phase start times (turn, transit, turn, ...; the last is the
    end), ``K + 1`` waypoints ``(x, y, z)``, ``K + 1`` headings (unwrapped, the first 0).
    """

    name = "waypoints"
    ranges_type = WaypointRanges

    @property
    def param_names(self) -> tuple[str, ...]:  # type: ignore[override]
        k = self.ranges.n_legs
        return (tuple(f"t{j}" for j in range(2 * k + 1))
                + tuple(f"{c}{j}" for j in range(k + 1) for c in "xyz") + tuple(f"psi{j}" for j in range(k + 1)))

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        r, k = self.ranges, self.ranges.n_legs
        points, headings, knots = np.zeros((k + 1, 3)), np.zeros(k + 1), [0.0]
        for j in range(k):
            turn = r.uniform(rng, "first_heading") if j == 0 else r.uniform(rng, "turn")
            headings[j + 1] = headings[j] + turn
            dist, dz = r.uniform(rng, "distance"), r.uniform(rng, "depth_change")
            speed, yaw_rate = r.uniform(rng, "speed"), r.uniform(rng, "yaw_rate")
            points[j + 1] = points[j] + (dist * np.cos(headings[j + 1]), dist * np.sin(headings[j + 1]), dz)
            knots.append(knots[-1] + max(MIN_TURN_TIME, MIN_JERK_PEAK * abs(turn) / yaw_rate))
            knots.append(knots[-1] + max(MIN_TURN_TIME, MIN_JERK_PEAK * float(np.hypot(dist, dz)) / speed))
        return np.concatenate([knots, points.ravel(), headings])

    def evaluate(self, params: np.ndarray, t: np.ndarray) -> TrajectoryOutput:
        k = self.ranges.n_legs
        n = t.shape[0]
        knots = params[:, :2 * k + 1]
        points = params[:, 2 * k + 1:2 * k + 1 + 3 * (k + 1)].reshape(n, k + 1, 3)
        headings = params[:, 2 * k + 1 + 3 * (k + 1):]
        phase = np.clip((knots[:, 1:-1] <= t[:, None]).sum(axis=1), 0, 2 * k - 1)
        rows = np.arange(n)
        t0, t1 = knots[rows, phase], knots[rows, phase + 1]
        length = t1 - t0
        s, ds, dds = min_jerk(np.clip((t - t0) / length, 0.0, 1.0))
        ds, dds = ds / length, dds / (length * length)
        leg = phase // 2
        turning = phase % 2 == 0
        p0, p1 = points[rows, leg], points[rows, leg + 1]
        psi0, psi1 = headings[rows, leg], headings[rows, leg + 1]
        p, v, a = zeros6(n)
        move = np.where(turning, 0.0, 1.0)[:, None]  # the position moves in a transit, the yaw in a turn
        p[:, :3] = p0 + move * s[:, None] * (p1 - p0)
        v[:, :3] = move * ds[:, None] * (p1 - p0)
        a[:, :3] = move * dds[:, None] * (p1 - p0)
        dpsi = np.where(turning, psi1 - psi0, 0.0)
        p[:, 5] = np.where(turning, psi0 + s * dpsi, psi1)
        v[:, 5], a[:, 5] = ds * dpsi, dds * dpsi
        return p, v, a


def turn_along(u: np.ndarray) -> tuple[np.ndarray, ...]:
    """Along-track shape of a survey turn, ``q(u) = u - 5u^4 + 6u^5 - 2u^6``, and its three derivatives.

    ``q = 0`` at both ends, ``q' = 1`` at 0 and ``-1`` at 1, ``q'' = q''' = 0`` at both: the turn leaves a leg
    and enters the next (opposite) one with matching velocity, acceleration and jerk.
    """
    w = 1.0 - u
    return (u * (1.0 + u * u * u * (-5.0 + u * (6.0 - 2.0 * u))), 1.0 + u * u * u * (-20.0 + u * (30.0 - 12.0 * u)),
            -60.0 * u * u * w * w, -120.0 * u * w * (1.0 - 2.0 * u))


def turn_across(u: np.ndarray) -> tuple[np.ndarray, ...]:
    """Across-track shape of a survey turn, ``S(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7`` (0 to 1), and three derivatives
    (the first three vanish at both ends)."""
    w = 1.0 - u
    return (u ** 4 * (35.0 + u * (-84.0 + u * (70.0 - 20.0 * u))), 140.0 * (u * w) ** 3,
            420.0 * (u * w) ** 2 * (1.0 - 2.0 * u), 840.0 * u * w * (1.0 + u * (-5.0 + 5.0 * u)))


#: Peak of ``S'(u)`` (at u = 1/2): a turn of duration ``TURN_PEAK W / U`` has speed ``U`` at its middle.
TURN_PEAK = 140.0 / 64.0


@dataclass(frozen=True)
class SurveyRanges(FamilyRanges):
    """Legs of ``leg_length`` (m), ``spacing`` (m) apart, flown at ``speed`` (m/s) along ``heading`` (rad) at constant
    depth; ``first_turns`` (+1 left, -1 right) gives the side the survey advances to."""

    leg_length: tuple[float, float] = bounded((6.0, 15.0), 0.1, 1000.0, "m")
    spacing: tuple[float, float] = bounded((1.5, 4.0), 0.1, 100.0, "m")
    speed: tuple[float, float] = bounded((0.2, 0.45), 0.01, 5.0, "m/s")
    heading: tuple[float, float] = bounded(HEADING, -np.pi, np.pi, "rad")
    first_turns: tuple[int, ...] = (-1, 1)

    def __post_init__(self) -> None:
        super().__post_init__()
        turns = tuple(self.first_turns)
        if not turns or any(d not in (-1, 1) for d in turns):
            raise ValueError(f"first_turns must be a non-empty tuple of -1 (right) and +1 (left), got {turns!r}")
        object.__setattr__(self, "first_turns", turns)


class SurveyFamily(ReferenceFamily):
    """A lawnmower survey at constant depth (see the module docstring and :class:`SurveyRanges`)."""

    name = "survey"
    ranges_type = SurveyRanges
    param_names = ("leg_length", "spacing", "speed", "heading", "first_turn")

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        r = self.ranges
        return np.array([r.uniform(rng, "leg_length"), r.uniform(rng, "spacing"), r.uniform(rng, "speed"),
                         r.uniform(rng, "heading"), float(r.first_turns[rng.integers(len(r.first_turns))])])

    def evaluate(self, params: np.ndarray, t: np.ndarray) -> TrajectoryOutput:
        length, spacing, speed, heading, side = params.T
        t_leg, t_turn = length / speed, TURN_PEAK * spacing / speed
        k = np.floor(t / (t_leg + t_turn))
        tau = t - k * (t_leg + t_turn)
        odd = np.mod(k, 2.0)
        e = 1.0 - 2.0 * odd  # +1 on even legs (along the heading), -1 on odd ones
        ax, ay = np.cos(heading), np.sin(heading)
        nx, ny = -side * ay, side * ax  # across-track: the side the survey advances to
        leg_yaw = heading + side * np.pi * odd
        in_turn = tau > t_leg
        u = np.clip((tau - t_leg) / t_turn, 0.0, 1.0)
        q = turn_along(u)
        c = turn_across(u)
        # along / across components and their derivatives: the leg (constant speed), or the turn
        along = [np.where(in_turn, e * length + e * speed * t_turn * q[0], e * speed * tau)]
        across = [np.where(in_turn, spacing * c[0], 0.0)]
        for j in (1, 2, 3):
            scale = t_turn ** (j - 1)
            along.append(np.where(in_turn, e * speed * q[j] / scale, e * speed if j == 1 else 0.0))
            across.append(np.where(in_turn, spacing * c[j] / (scale * t_turn), 0.0))
        start_along = odd * length
        start_across = k * spacing
        p, v, a = zeros6(t.shape[0])
        pa, pc = start_along + along[0], start_across + across[0]
        p[:, 0], p[:, 1] = ax * pa + nx * pc, ay * pa + ny * pc
        for out, j in ((v, 1), (a, 2)):
            out[:, 0], out[:, 1] = ax * along[j] + nx * across[j], ay * along[j] + ny * across[j]
        # yaw along the path: the leg's heading turned by the angle of the velocity from the leg direction
        va, vc, aa, ac, ja, jc = e * along[1], across[1], e * along[2], across[2], e * along[3], across[3]
        speed2 = va * va + vc * vc
        cross = va * ac - vc * aa
        turn_sign = side * e
        p[:, 5] = leg_yaw + turn_sign * np.arctan2(vc, va)
        v[:, 5] = turn_sign * cross / speed2
        a[:, 5] = turn_sign * ((va * jc - vc * ja) / speed2 - cross * 2.0 * (va * aa + vc * ac) / (speed2 * speed2))
        return p, v, a
