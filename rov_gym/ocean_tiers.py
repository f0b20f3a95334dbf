"""The ocean tiers: named :class:`~rov_gym.ocean.OceanConditions` and their scenarios (docs/ocean.md).

Each tier adds one model to the one before; every tier scenario is ``field`` (T200 thrusters, randomised
plant, random initial pose, 10 ms control period, 40 s helix) with its slowly varying sinusoidal current
replaced by the tier's conditions, and its own disjoint seed sets (disjoint from ``field``'s too):

==================  =====================================================================================
``ocean-current``   Gauss-Markov current (speed, direction, vertical angle), power-law profile above a 30 m seabed
``ocean-waves``     + JONSWAP waves (Hs 0.5 m, Tp 6 s, spread), felt near the surface the helix starts from
``ocean-nav``       + navigation sensors (AHRS, gyro, accelerometer, DVL, depth, USBL), the shipped estimator observed
``ocean-fault``     + one thruster losing 30-80 % of its effectiveness from a random time in 5-20 s
==================  =====================================================================================

The conditions combine with any reference: ``get_scenario("suite-...", conditions="ocean-nav")`` (a tier
name), or :func:`with_tier`.
"""

from __future__ import annotations

import dataclasses

from rov_gym.ocean import CurrentModel, Navigation, OceanConditions, ThrusterFault, WaveModel
from rov_gym.seed_sets import TIER_FIRST_BLOCK, seed_block

_CURRENT = OceanConditions(name="ocean-current", current=CurrentModel(profile="power"), water_depth=30.0)
_WAVES = dataclasses.replace(_CURRENT, name="ocean-waves", waves=WaveModel())
_NAV = dataclasses.replace(_WAVES, name="ocean-nav", navigation=Navigation(mode="estimator"))
_FAULT = dataclasses.replace(_NAV, name="ocean-fault", fault=ThrusterFault())

#: The tiers by name, in order.
TIERS: dict[str, OceanConditions] = {c.name: c for c in (_CURRENT, _WAVES, _NAV, _FAULT)}

#: Gymnasium ids of the tier scenarios (``ROVTrack-<Tier>-v0``).
TIER_ENV_IDS: dict[str, str] = {name: "ROVTrack-" + "".join(p.capitalize() for p in name.split("-")) + "-v0"
                                for name in TIERS}

_DESCRIPTIONS = {
    "ocean-current": "field with a Gauss-Markov current (mean 0.2 m/s, random direction, 1/7 power-law profile "
                     "above a 30 m seabed) instead of its sinusoidal one.",
    "ocean-waves": "ocean-current + JONSWAP waves (Hs 0.5 m, Tp 6 s, cos^20 spreading) near the surface.",
    "ocean-nav": "ocean-waves + AHRS, gyro, accelerometer, DVL, pressure depth and USBL sensors; the controller "
                 "sees the shipped Kalman filter's estimate.",
    "ocean-fault": "ocean-nav + one thruster losing 30-80 % of its effectiveness from a random onset in 5-20 s.",
}


def tier_seeds(index: int) -> dict[str, tuple[int, ...]]:
    """Training, validation and test seeds of tier ``index`` (0, 1, ...): seed block ``TIER_FIRST_BLOCK + index``
    (:mod:`rov_gym.seed_sets`), disjoint from every other task's."""
    return seed_block(TIER_FIRST_BLOCK + index, 1000, 100, 200)


def tier_scenarios(field_scenario):
    """The tier scenarios, built on ``field`` (passed in: this module is imported by :mod:`rov_gym.scenarios`)."""
    out = {}
    for index, (name, cond) in enumerate(TIERS.items()):
        out[name] = field_scenario.replace(
            name=name, description=_DESCRIPTIONS[name], conditions=cond,
            randomization={"current_speed_max": 0.0}, **tier_seeds(index))
    return out


def with_tier(scenario, tier: str):
    """``scenario`` under the conditions of ``tier`` (its reference, vehicle and seeds unchanged)."""
    return scenario.replace(conditions=tier)
