"""The reference-suite scenarios (docs/reference-suite.md): one task per family, a mixed training task, under ``field``.

Every task is ``field`` (T200 thrusters, randomised plant, current up to 0.3 m/s, sensor noise, random initial
pose, 10 ms, 40 s) with another reference, and its own published seed sets, disjoint from each other's and
from ``field``'s. ``suite-mixed`` draws the family per episode from the training families; the held-out family
(:data:`rov_gym.references.HELD_OUT_FAMILY`, ``lissajous``) is in no training default, so a policy trained on
``suite-mixed`` and scored on ``suite-lissajous`` is scored on paths it never saw.
"""

from __future__ import annotations

from typing import Any

from rov_gym.references import FAMILIES, HELD_OUT_FAMILY, MIXED, TRAINING_FAMILIES
from rov_gym.seed_sets import SUITE_FIRST_BLOCK, seed_block

#: Task name per family (``suite-<family>``, the helix family is ``suite-helix``).
FAMILY_TASKS = {family: "suite-" + family.removesuffix("-family") for family in FAMILIES}
MIXED_TASK = "suite-mixed"
HELD_OUT_TASK = FAMILY_TASKS[HELD_OUT_FAMILY]
#: The benchmark's default tasks: every family (the held-out one included), in registry order.
BENCHMARK_TASKS = tuple(FAMILY_TASKS.values())
#: Seeds per set; task ``k`` has the seed block ``SUITE_FIRST_BLOCK + k`` (:mod:`rov_gym.seed_sets`).
N_TRAIN, N_VALIDATION, N_TEST = 1000, 100, 50


def _seed_sets(k: int) -> dict[str, tuple[int, ...]]:
    return seed_block(SUITE_FIRST_BLOCK + k, N_TRAIN, N_VALIDATION, N_TEST)


_DESCRIPTIONS = {
    "helix-family": "helix of random radius, rate, climb, direction, heading and yaw mode",
    "lemniscate": "figure-eight (lemniscate of Gerono) in a random plane and orientation",
    "lissajous": "3-D Lissajous curve with a Lissajous yaw (held out of the training defaults)",
    "waypoints": "random waypoints, minimum-jerk turn-then-transit legs, yaw along the path",
    "survey": "lawnmower survey at constant depth, straight legs and smooth turns, yaw along the path",
    "station": "station keeping with setpoint steps in all 6 DOF through Fossen's third-order reference model",
}


def suite_task_fields() -> dict[str, dict[str, Any]]:
    """Each suite task's name and the :class:`~rov_gym.scenarios.Scenario` fields it changes from ``field``
    (reference, description, seed sets); :mod:`rov_gym.scenarios` builds the tasks from them."""
    tasks = {FAMILY_TASKS[family]: {"trajectory": family, "trajectory_kwargs": {}, **_seed_sets(k),
                                    "description": f"Reference suite, field conditions: {_DESCRIPTIONS[family]}."}
             for k, family in enumerate(FAMILIES)}
    tasks[MIXED_TASK] = {"trajectory": MIXED, "trajectory_kwargs": {}, **_seed_sets(len(FAMILIES)),
                         "description": "Reference suite, field conditions: one of "
                                        f"{', '.join(TRAINING_FAMILIES)} per episode (training)."}
    return tasks
