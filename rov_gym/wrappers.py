"""Gymnasium wrappers for training on ``ROVTrack-v0`` with generic RL tools (rl_zoo3's ``env_wrapper``).

``ROVTrack-v0``'s reward is never positive (minus the squared tracking error and effort), so for a learner
an episode that ends early by diverging costs less than one that survives with a moderate error: PPO trained
on 40 s ``field`` episodes with rl_zoo3 learned to flip the vehicle within a second (README, "RL Baselines3
Zoo"). :class:`SurvivalBonus` adds a constant to every step's reward, so that staying in the episode is worth
more than leaving it. It changes neither observations nor episode ends: a policy trained with it is
evaluated on the plain environment.
"""

from __future__ import annotations

import math
from typing import ClassVar, SupportsFloat

import gymnasium as gym


class SurvivalBonus(gym.RewardWrapper):
    """``reward + bonus`` on every step (also the diverging one, which still pays the divergence penalty).

    Args:
        env: The environment.
        bonus: Added to each step's reward; finite and ``>= 0``. With the default 5, a step's reward is
            positive while the squared position plus attitude error stays below about 5 (m², rad²).
    """

    #: Changes only the reward: evaluations need not replay it (``agents.sb3_policy`` does not warn about it).
    REWARD_ONLY: ClassVar[bool] = True

    def __init__(self, env: gym.Env, bonus: float = 5.0) -> None:
        super().__init__(env)
        bonus = float(bonus)
        if not math.isfinite(bonus) or bonus < 0:
            raise ValueError(f"bonus must be a finite number >= 0, got {bonus}")
        self.bonus = bonus

    def reward(self, reward: SupportsFloat) -> float:
        return float(reward) + self.bonus

    def __repr__(self) -> str:
        return f"SurvivalBonus({self.env!r}, bonus={self.bonus:g})"


def is_reward_only(wrapper_name: str) -> bool:
    """Whether a dotted wrapper name (as in rl_zoo3's ``env_wrapper``) is one of this module's reward-only wrappers."""
    module, _, name = str(wrapper_name).rpartition(".")
    return module == __name__ and bool(getattr(globals().get(name), "REWARD_ONLY", False))


__all__ = ["SurvivalBonus", "is_reward_only"]
