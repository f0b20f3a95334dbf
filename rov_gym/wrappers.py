"""Gymnasium wrappers for training on ``ROVTrack-v0`` with generic RL tools (rl_zoo3's ``env_wrapper``).

``ROVTrack-v0``'s reward is never positive (minus the squared tracking error and effort), so for a learner
an episode that ends early by diverging costs less than one that survives with a moderate error: PPO trained
on 40 s ``field`` episodes with rl_zoo3 learned to flip the vehicle within a second (README, "RL Baselines3
Zoo"). :class:`SurvivalBonus` adds a constant to every step's reward, so that staying in the episode is worth
more than leaving it. It changes neither observations nor episode ends: a policy trained with it is
evaluated on the plain environment.

:class:`TrackingFeatures` replaces the observation (absolute pose, reference and time) by the 27 body-frame
tracking features of :mod:`rov_gym.features`: nothing in them depends on where the path is or on the time, so a
generic learner meets the same inputs late in a 40 s episode as early in it. It is a pure function of each
observation, so an evaluation replays it (:func:`replayed_observation`; ``agents.sb3_policy`` applies it to
rl_zoo3 runs trained with it).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any, ClassVar, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rov_gym.features import TRACKING_FEATURE_DIM, tracking_features, tracking_scales
from rov_gym.spaces import OBS_DIM


class SurvivalBonus(gym.RewardWrapper, gym.utils.RecordConstructorArgs):
    """``reward + bonus`` on every step (also the diverging one, which still pays the divergence penalty).

    Args:
        env: The environment.
        bonus: Added to each step's reward; finite and ``>= 0``. With the default 5, a step's reward is
            positive while the squared position plus attitude error stays below about 5 (m², rad²).
    """

    #: Changes only the reward: evaluations need not replay it (``agents.sb3_policy`` does not warn about it).
    REWARD_ONLY: ClassVar[bool] = True

    def __init__(self, env: gym.Env, bonus: float = 5.0) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, bonus=bonus)
        gym.RewardWrapper.__init__(self, env)
        bonus = float(bonus)
        if not math.isfinite(bonus) or bonus < 0:
            raise ValueError(f"bonus must be a finite number >= 0, got {bonus}")
        self.bonus = bonus

    def reward(self, reward: SupportsFloat) -> float:
        return float(reward) + self.bonus

    def __repr__(self) -> str:
        return f"SurvivalBonus({self.env!r}, bonus={self.bonus:g})"


class TrackingFeatures(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Observations as :func:`rov_gym.features.tracking_features`, ``float32``, clipped to ``[-clip, clip]``.

    Args:
        env: A ``ROVTrack-v0`` environment (observation space of shape ``(31,)``).
        clip: Bound of every feature; finite and ``> 0``.
        **scales: Symlog scales, any of :data:`rov_gym.features.TRACKING_SCALES` (finite, ``> 0``).
    """

    #: A pure function of each observation: evaluations replay it (:func:`replayed_observation`).
    OBSERVATION_FUNCTION: ClassVar[bool] = True

    def __init__(self, env: gym.Env, clip: float = 10.0, **scales: float) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, clip=clip, **scales)
        gym.ObservationWrapper.__init__(self, env)
        if getattr(env.observation_space, "shape", None) != (OBS_DIM,):
            raise ValueError(f"TrackingFeatures needs ROVTrack-v0's observation of shape ({OBS_DIM},), got "
                             f"{env.observation_space}")
        self.transform = self.batch_transform(clip=clip, **scales)
        self.observation_space = self.transform.observation_space

    @classmethod
    def batch_transform(cls, **kwargs: Any) -> TrackingTransform:
        """The map of ``observation`` for batches, from the wrapper's kwargs (no environment needed)."""
        return TrackingTransform(**kwargs)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return self.transform(np.asarray(observation)[None])[0]


class TrackingTransform:
    """The batched map of :class:`TrackingFeatures`: ``(n, 31)`` observations to ``float32`` ``(n, 27)``."""

    def __init__(self, clip: float = 10.0, **scales: float) -> None:
        clip = float(clip)
        if not (math.isfinite(clip) and clip > 0):
            raise ValueError(f"clip must be a finite number > 0, got {clip}")
        self.clip, self.scales = clip, tracking_scales(**scales)
        self.observation_space = spaces.Box(-clip, clip, (TRACKING_FEATURE_DIM,), np.float32)

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        out = tracking_features(observations, self.scales)
        return np.clip(out, -self.clip, self.clip).astype(np.float32)

    def __repr__(self) -> str:
        return f"TrackingFeatures(clip={self.clip:g}, {self.scales})"


def replayed_observation(wrapper_name: str, kwargs: Mapping[str, Any] | None = None
                         ) -> Callable[[np.ndarray], np.ndarray] | None:
    """The batched observation map of a dotted wrapper name (as in rl_zoo3's ``env_wrapper``) with its kwargs,
    for one of this module's observation-function wrappers; ``None`` for any other wrapper."""
    module, _, name = str(wrapper_name).rpartition(".")
    cls = globals().get(name) if module == __name__ else None
    if not getattr(cls, "OBSERVATION_FUNCTION", False):
        return None
    return cls.batch_transform(**dict(kwargs or {}))


def is_reward_only(wrapper_name: str) -> bool:
    """Whether a dotted wrapper name (as in rl_zoo3's ``env_wrapper``) is one of this module's reward-only wrappers."""
    module, _, name = str(wrapper_name).rpartition(".")
    return module == __name__ and bool(getattr(globals().get(name), "REWARD_ONLY", False))


__all__ = ["SurvivalBonus", "TrackingFeatures", "is_reward_only", "replayed_observation", "TrackingTransform"]
