"""Training and validation environments: :class:`train.residual_env.ResidualVecEnv` on a scenario with a base
controller (M4, or ``"none"`` for a policy trained from scratch).

* Training: ``n_envs`` environments on the scenario's ``train_seeds`` (a permutation fixed by the run's seed),
  episodes optionally shortened to ``train_duration`` seconds (``python -m train`` runs full episodes: a residual
  trained on 20 s episodes of ``field`` met states of M4's adaptive weights after 20 s it had never seen and
  raised the t >= t_ss error on 40 s validation episodes 4.5-fold).
* Validation: the first ``n_eval`` of the scenario's ``validation_seeds``, one environment per episode (the whole
  validation is one batched rollout), full duration, the same episodes at every evaluation (the env restarts its
  seed list on ``reset()``). Test seeds are never used here.

Both are wrapped in ``VecMonitor`` (episode returns for SB3's logs and ``evaluate_policy``).
"""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.vec_env import VecMonitor

from agents.residual_features import ResidualConfig, ZeroPolicy
from rov_gym.scenarios import get_scenario
from train.residual_env import ResidualVecEnv, RewardShaping

#: The base-controller name of a policy trained from scratch (no base controller: the residual is the action).
NO_BASE = ZeroPolicy.name


def base_factory(base: str = "M4", base_kwargs: dict[str, Any] | None = None):
    """A callable ``env -> controller`` for :class:`ResidualVecEnv` (imports :mod:`agents` lazily)."""

    def make(env: Any) -> Any:
        if base == NO_BASE:
            return ZeroPolicy()
        from agents import make_policy

        return make_policy(base, env, **(base_kwargs or {}))

    return make


def make_train_env(n_envs: int, residual: ResidualConfig, *, reward: RewardShaping | None = None,
                   scenario: str = "field", conditions: str | None = None, train_duration: float | None = None,
                   base: str = "M4", base_kwargs: dict[str, Any] | None = None, seed: int = 0) -> VecMonitor:
    """The batched training env: the scenario's training seeds, permuted by ``seed``; ``conditions`` names an ocean
    tier whose conditions replace the scenario's (``get_scenario(scenario, conditions=...)``)."""
    sc = get_scenario(scenario)
    overrides: dict[str, Any] = {} if conditions is None else {"conditions": conditions}
    if train_duration is not None and train_duration < sc.duration:
        overrides["duration"] = float(train_duration)
    seeds = sc.train_seeds or None
    env = ResidualVecEnv(n_envs, base=base_factory(base, base_kwargs), config=residual, reward=reward, seeds=seeds,
                         shuffle=seeds is not None, scenario=scenario, **overrides)
    env.seed(seed)
    return VecMonitor(env)


def make_eval_env(n_eval: int, residual: ResidualConfig, *, reward: RewardShaping | None = None,
                  scenario: str = "field", conditions: str | None = None, base: str = "M4",
                  base_kwargs: dict[str, Any] | None = None, seed_offset: int = 0, duration: float | None = None,
                  randomization: dict[str, Any] | None = None) -> VecMonitor:
    """The validation env: the scenario's validation seeds from ``seed_offset`` on, in order; ``conditions`` as in
    :func:`make_train_env`, ``duration`` shortens the episodes, ``randomization`` overrides fields of the scenario's
    :class:`~rov_gym.Randomization`."""
    sc = get_scenario(scenario)
    seeds = list(sc.validation_seeds[seed_offset:seed_offset + n_eval]) if sc.validation_seeds else None
    if seeds is not None and len(seeds) < n_eval:
        raise ValueError(f"scenario {scenario!r} has only {len(sc.validation_seeds)} validation seeds")
    overrides: dict[str, Any] = {} if duration is None or duration >= sc.duration else {"duration": float(duration)}
    if conditions is not None:
        overrides["conditions"] = conditions
    if randomization:
        overrides["randomization"] = dict(randomization)
    env = ResidualVecEnv(n_eval, base=base_factory(base, base_kwargs), config=residual, reward=reward, seeds=seeds,
                         shuffle=False, scenario=scenario, **overrides)
    if seeds is None:
        env.seed(100_000)
    return VecMonitor(env)
