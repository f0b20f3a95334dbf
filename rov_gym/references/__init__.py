"""The reference suite (docs/reference-suite.md): families of references with per-episode parameters.

==================  ====================================================================================
``helix-family``    helix of random radius, rate, climb, direction, heading and yaw mode (rate/path/fixed)
``lemniscate``      figure-eight (lemniscate of Gerono) in a random plane and orientation
``lissajous``       3-D Lissajous curve with a Lissajous yaw
``waypoints``       random waypoints, minimum-jerk turn-then-transit legs, yaw along the path
``survey``          lawnmower at constant depth: straight legs, C³ turns, yaw along the path
``station``         setpoint steps in all six DOF through Fossen's third-order reference model
``mixed``           one of ``families`` (names, default all but ``lissajous``) drawn per episode
==================  ====================================================================================

A scenario names one by ``trajectory=`` and overrides its ranges by ``trajectory_kwargs=``; a user passes a
:class:`ReferenceFamily` instance (or a time-only trajectory) as ``trajectory=`` to the environments.
:func:`check_feasible` checks any reference against the vehicle and actuator.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from rov_gym import validation
from rov_gym.references.base import FamilyMember, FamilyRanges, ReferenceFamily, TrajectoryOutput
from rov_gym.references.feasibility import FeasibilityReport, check_feasible, family_samples, steady_speed
from rov_gym.references.paths import SurveyFamily, SurveyRanges, WaypointFamily, WaypointRanges
from rov_gym.references.periodic import (
    HelixFamily,
    HelixRanges,
    LemniscateFamily,
    LemniscateRanges,
    LissajousFamily,
    LissajousRanges,
)
from rov_gym.references.rows import FamilyRows, MixtureRows, ModelRows, ReferenceRows, TableRows, rows_for
from rov_gym.references.station import StationKeepingFamily, StationRanges

FAMILIES: dict[str, type[ReferenceFamily]] = {
    f.name: f for f in (HelixFamily, LemniscateFamily, LissajousFamily, WaypointFamily, SurveyFamily,
                        StationKeepingFamily)
}
MIXED = "mixed"
#: The family no training default uses: generalisation is reported on it (docs/reference-suite.md says why).
HELD_OUT_FAMILY = "lissajous"
TRAINING_FAMILIES = tuple(name for name in FAMILIES if name != HELD_OUT_FAMILY)


def is_family_name(name: str) -> bool:
    """Whether ``name`` names a family or the mixture (a scenario's ``trajectory``)."""
    return name in FAMILIES or name == MIXED


def make_family(name: str, **kwargs: Any) -> ReferenceFamily:
    """A family by name with its ranges overridden by ``kwargs`` (named errors for unknown names and keys)."""
    if name not in FAMILIES:
        raise ValueError(f"unknown reference family {name!r}; valid names: {sorted(FAMILIES)}")
    return FAMILIES[name](**kwargs)


def mixture(families: Sequence[str] = TRAINING_FAMILIES,
            family_kwargs: Mapping[str, Mapping[str, Any]] | None = None) -> list[ReferenceFamily]:
    """The families of a mixture: names (at least one, no repeats), each with optional range overrides."""
    if isinstance(families, str) or not isinstance(families, Sequence) or not families:
        raise TypeError(f"families must be a non-empty list of names from {sorted(FAMILIES)}, got "
                        f"{validation.describe(families)}")
    if len(set(families)) != len(families):
        raise ValueError(f"families must not repeat a name, got {list(families)}")
    extra = validation.mapping(family_kwargs or {}, "family_kwargs", families)
    return [make_family(name, **dict(extra.get(name, {}))) for name in families]


def make_rows(name: str, kwargs: Mapping[str, Any], n: int, n_steps: int, dt: float) -> ReferenceRows:
    """The simulator's reference rows for a scenario's family ``name`` (or ``"mixed"``) and ``trajectory_kwargs``."""
    if name == MIXED:
        extra = validation.mapping(kwargs, "mixed trajectory_kwargs", ("families", "family_kwargs"))
        return MixtureRows(mixture(**extra), n, n_steps, dt)
    return rows_for(make_family(name, **dict(kwargs)), n, n_steps, dt)


__all__ = [
    "FAMILIES", "HELD_OUT_FAMILY", "MIXED", "TRAINING_FAMILIES", "FamilyMember", "FamilyRanges", "FamilyRows",
    "FeasibilityReport", "HelixFamily", "HelixRanges", "LemniscateFamily", "LemniscateRanges", "LissajousFamily",
    "LissajousRanges", "MixtureRows", "ModelRows", "ReferenceFamily", "ReferenceRows", "StationKeepingFamily",
    "StationRanges", "SurveyFamily", "SurveyRanges", "TableRows", "TrajectoryOutput", "WaypointFamily",
    "WaypointRanges", "check_feasible", "family_samples", "is_family_name", "make_family", "make_rows", "mixture",
    "rows_for", "steady_speed",
]
