"""What every reference family shares: parameter ranges held as data, the family interface, the output layout.

A *family* is a set of references with per-episode parameters: :meth:`ReferenceFamily.draw` draws one
parameter row from an episode's generator, :meth:`ReferenceFamily.evaluate` gives the pose and its two
analytic time derivatives for a batch of environments, each with its own parameter row and its own time
(``params`` ``(N, k)``, ``t`` ``(N,)`` -> three ``(N, 6)`` arrays). A family's parameter ranges are one
frozen dataclass (:class:`FamilyRanges`), validated at construction, so a scenario or a user overrides
them by name (``trajectory_kwargs={"radius": (2.0, 4.0)}``).

Every family starts at the origin with the attitude zero except the yaw, ``|psi_d(0)| <= pi/4``
(its heading range), so the initial error of a scenario's ``eta0`` is the same for every family.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np

from rov_gym import validation

TrajectoryOutput = tuple[np.ndarray, np.ndarray, np.ndarray]
Interval = tuple[float, float]


def bounded(default: Interval, lo: float, hi: float, unit: str = "") -> Any:
    """A :class:`FamilyRanges` field: an interval ``(low, high)`` that must lie within ``[lo, hi]``."""
    return dataclasses.field(default=default, metadata={"bounds": (lo, hi), "unit": unit})


def interval(value: Any, name: str, lo: float, hi: float) -> Interval:
    """``value`` as ``(low, high)`` with ``lo <= low <= high <= hi`` (a number ``x`` is ``(x, x)``).

    Raises:
        TypeError: not a number or a pair of numbers.
        ValueError: a wrong length, ``low > high`` or a bound outside ``[lo, hi]`` (all named).
    """
    arr = validation.real_array(value, name)
    if arr.ndim == 0:
        arr = np.array([arr, arr], dtype=float)
    if arr.shape != (2,):
        raise ValueError(f"{name} must be a number or a pair (low, high), got {validation.describe(value)}")
    low = validation.real_number(arr[0], f"{name}[0]", minimum=lo, maximum=hi)
    high = validation.real_number(arr[1], f"{name}[1]", minimum=lo, maximum=hi)
    if low > high:
        raise ValueError(f"{name} must be (low, high) with low <= high, got {validation.describe(value)}")
    return (low, high)


@dataclasses.dataclass(frozen=True)
class FamilyRanges:
    """Base of a family's parameter ranges: every field made with :func:`bounded` is checked at construction."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if "bounds" in f.metadata:
                lo, hi = f.metadata["bounds"]
                object.__setattr__(self, f.name, interval(getattr(self, f.name), f.name, lo, hi))

    def uniform(self, rng: np.random.Generator, name: str) -> float:
        """One draw of ``U(low, high)`` of the range ``name`` (a degenerate range gives its value, no draw)."""
        low, high = getattr(self, name)
        return low if low == high else float(rng.uniform(low, high))


class ReferenceFamily(ABC):
    """A set of references with per-episode parameters (see the module docstring).

    Subclasses set :attr:`name`, :attr:`ranges_type` and :attr:`param_names` (the layout of a parameter row)
    and implement :meth:`draw` and :meth:`evaluate`. Stateful families (the reference model) also implement
    :meth:`initial_state` / :meth:`advance` / :meth:`output` and set :attr:`stateful`.

    Args:
        ranges: A :attr:`ranges_type` instance, or ``None`` for the defaults.
        **overrides: Fields of :attr:`ranges_type` to change (validated, named errors).
    """

    name: ClassVar[str]
    ranges_type: ClassVar[type[FamilyRanges]]
    param_names: ClassVar[tuple[str, ...]]
    stateful: ClassVar[bool] = False

    def __init__(self, ranges: FamilyRanges | None = None, **overrides: Any) -> None:
        if ranges is not None and not isinstance(ranges, self.ranges_type):
            raise TypeError(f"ranges of the {self.name!r} family must be a {self.ranges_type.__name__}, got "
                            f"{validation.describe(ranges)}")
        base = ranges if ranges is not None else self.ranges_type()
        keys = [f.name for f in dataclasses.fields(self.ranges_type)]
        changes = validation.mapping(overrides, f"{self.name} family parameter", keys)
        self.ranges = dataclasses.replace(base, **changes) if changes else base

    @property
    def n_params(self) -> int:
        """Length of a parameter row."""
        return len(self.param_names)

    @abstractmethod
    def draw(self, rng: np.random.Generator) -> np.ndarray:
        """One episode's parameter row ``(n_params,)`` drawn from ``rng`` within :attr:`ranges`."""

    @abstractmethod
    def evaluate(self, params: np.ndarray, t: np.ndarray) -> TrajectoryOutput:
        """``(eta_d, eta_d_dot, eta_d_ddot)``, each ``(N, 6)``, for parameter rows ``(N, k)`` at times ``(N,)``."""

    def member(self, params: np.ndarray) -> FamilyMember:
        """The reference of one parameter row as a time-only trajectory (``evaluate(t)`` for any shape of ``t``)."""
        return FamilyMember(self, np.asarray(params, dtype=float))

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.ranges!r})"


@dataclasses.dataclass(frozen=True)
class FamilyMember:
    """One member of a family (fixed parameters) as a :class:`rov_gym.trajectories.Trajectory`."""

    family: ReferenceFamily
    params: np.ndarray

    def evaluate(self, t: np.ndarray) -> TrajectoryOutput:
        t = np.asarray(t, dtype=float)
        if self.family.stateful:
            raise TypeError(f"the {self.family.name!r} family integrates its state with the plant; use "
                            "rollout(dt, n_steps) for a member's reference")
        flat = t.reshape(-1)
        p, v, a = self.family.evaluate(np.broadcast_to(self.params, (flat.size, self.params.size)), flat)
        shape = t.shape + (6,)
        return p.reshape(shape), v.reshape(shape), a.reshape(shape)


def zeros6(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Three zero ``(n, 6)`` arrays (pose, velocity, acceleration) for a family to fill."""
    return np.zeros((n, 6)), np.zeros((n, 6)), np.zeros((n, 6))


def rotate_xy(angle: np.ndarray, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``R_z(angle) [x, y]``, elementwise (the horizontal rotation of a path)."""
    c, s = np.cos(angle), np.sin(angle)
    return c * x - s * y, s * x + c * y
