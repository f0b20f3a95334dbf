"""ROVTrack: a 6-DOF BlueROV2 simulator and the ``ROVTrack-v0`` Gymnasium environment.

Importing the package registers ``ROVTrack-v0`` and one id per named scenario (``ROVTrack-Field-v0``,
``ROVTrack-Survey-v0``, ...: :func:`task_env_id`), idempotently::

    import gymnasium as gym
    import rov_gym  # noqa: F401

    env = gym.make("ROVTrack-v0", scenario="paper-example-2")
    venv = gym.make_vec("ROVTrack-v0", num_envs=1024, vectorization_mode="vector_entry_point")
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

import gymnasium as gym

from rov_gym.env import ROVTrackEnv
from rov_gym.ocean import OceanConditions
from rov_gym.ocean_tiers import TIER_ENV_IDS, TIERS
from rov_gym.params import VehicleParams, available_vehicles, load_vehicle
from rov_gym.references import FeasibilityReport, ReferenceFamily, check_feasible
from rov_gym.scenarios import SCENARIOS, Randomization, RewardConfig, Scenario, available_scenarios, get_scenario
from rov_gym.spaces import DOF_NAMES, OBS_DIM, OBS_SLICES, WRENCH_NAMES, split_observation
from rov_gym.vector_env import ROVTrackVectorEnv

try:
    __version__ = version("rovtrack")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

ENV_ID = "ROVTrack-v0"


def task_env_id(scenario: str) -> str:
    """The Gymnasium id of a named scenario: ``field`` -> ``ROVTrack-Field-v0``, ``suite-survey`` ->
    ``ROVTrack-Survey-v0``, ``paper-example-1`` -> ``ROVTrack-PaperExample1-v0``."""
    words = scenario.removeprefix("suite-").split("-")
    return "ROVTrack-" + "".join(w[:1].upper() + w[1:] for w in words) + "-v0"


def register_envs() -> None:
    """Register ``ROVTrack-v0`` and every named scenario's id with Gymnasium (those not registered yet)."""
    # No max_episode_steps: the scenario's duration truncates, and make_vec passes the
    # spec kwargs through to the vector entry point unchanged.
    ids = {ENV_ID: {}, **{task_env_id(name): {"scenario": name} for name in SCENARIOS}}
    for env_id, kwargs in ids.items():
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="rov_gym.env:ROVTrackEnv",
                         vector_entry_point="rov_gym.vector_env:ROVTrackVectorEnv", kwargs=kwargs)


register_envs()

__all__ = [
    "DOF_NAMES", "ENV_ID", "FeasibilityReport", "ReferenceFamily", "check_feasible", "task_env_id",
    "OBS_DIM", "OBS_SLICES", "SCENARIOS", "TIERS", "TIER_ENV_IDS", "WRENCH_NAMES",
    "OceanConditions", "ROVTrackEnv", "ROVTrackVectorEnv",
    "Randomization", "RewardConfig", "Scenario", "VehicleParams", "__version__", "available_scenarios",
    "available_vehicles", "get_scenario", "load_vehicle", "register_envs", "split_observation",
]
