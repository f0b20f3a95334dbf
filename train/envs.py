"""Training and evaluation environments: :class:`train.residual_env.ResidualVecEnv` on the ``field`` scenario with M4.

* Training: ``n_envs`` environments on the scenario's ``train_seeds`` (a permutation fixed by the run's seed),
  episodes shortened to ``train_duration`` seconds (default 20 s: on ``field``, >99.9 % of M4's squared position
  error falls in the first 10 s and its slow post-transient tail (windup of the adaptive weights) is over by
  ~20 s, so longer episodes mostly add near-zero rewards).
* Evaluation: the first ``n_eval`` of the scenario's held-out ``eval_seeds``, full duration, same episodes
  at every evaluation (the env restarts its seed list on ``reset()``).

Both are wrapped in ``VecMonitor`` (episode returns for SB3's logs and ``evaluate_policy``).
"""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.vec_env import VecMonitor

from agents.residual_features import ResidualConfig
from rov_gym.scenarios import get_scenario
from train.residual_env import ResidualVecEnv


def base_factory(base: str = "M4", base_kwargs: dict[str, Any] | None = None):
    """A callable ``env -> controller`` for :class:`ResidualVecEnv` (imports :mod:`agents` lazily)."""

    def make(env: Any) -> Any:
        from agents import make_policy

        return make_policy(base, env, **(base_kwargs or {}))

    return make


def make_train_env(n_envs: int, residual: ResidualConfig, *, scenario: str = "field",
                   train_duration: float | None = 20.0, base: str = "M4", base_kwargs: dict[str, Any] | None = None,
                   seed: int = 0) -> VecMonitor:
    sc = get_scenario(scenario)
    overrides: dict[str, Any] = {}
    if train_duration is not None and train_duration < sc.duration:
        overrides["duration"] = float(train_duration)
    seeds = sc.train_seeds or None
    env = ResidualVecEnv(n_envs, base=base_factory(base, base_kwargs), config=residual, seeds=seeds,
                         shuffle=seeds is not None, scenario=scenario, **overrides)
    env.seed(seed)
    return VecMonitor(env)


def make_eval_env(n_eval: int, residual: ResidualConfig, *, scenario: str = "field", base: str = "M4",
                  base_kwargs: dict[str, Any] | None = None, seed_offset: int = 0,
                  duration: float | None = None) -> VecMonitor:
    sc = get_scenario(scenario)
    seeds = list(sc.eval_seeds[seed_offset:seed_offset + n_eval]) if sc.eval_seeds else None
    if seeds is not None and len(seeds) < n_eval:
        raise ValueError(f"scenario {scenario!r} has only {len(sc.eval_seeds)} eval seeds")
    overrides = {} if duration is None or duration >= sc.duration else {"duration": float(duration)}
    env = ResidualVecEnv(n_eval, base=base_factory(base, base_kwargs), config=residual, seeds=seeds, shuffle=False,
                         scenario=scenario, **overrides)
    if seeds is None:
        env.seed(100_000)
    return VecMonitor(env)
