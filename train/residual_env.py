"""Residual-RL training environments on ``ROVTrack-v0``: a base controller inside, a held, bounded residual
as the learner's action (single :class:`ResidualEnv`, SB3 :class:`ResidualVecEnv`).

The rule that runs the base controller, holds the residual and combines the actions is
:class:`agents.residual_features.ResidualStepper` (the one a shipped :class:`agents.residual.ResidualPolicy`
runs at inference); the features are :func:`agents.residual_features.residual_features`. This module adds
what only training needs: the native batched simulator around the stepper (:class:`ResidualBatch`), the
reward shaping, episode seed lists and episode statistics. :class:`ResidualEnv` is the ``N = 1`` case of
:class:`ResidualBatch`, as ``ROVTrack-v0``'s single environment is the ``N = 1`` case of its simulator.

Reward (:class:`RewardShaping`)
-------------------------------
Per control step ``k`` of the hold, on the true state after the step, summed over the hold and multiplied by
``reward_scale``:

* ``env_weight * r_k``, ``r_k`` being ``ROVTrack-v0``'s reward ``-(|e_p|^2 + |e_att|^2 + w_effort |a_k|^2)``
  (``a_k`` the *total* normalised action) and its divergence penalty;
* ``- effort_weight * ||tau_applied,k||^2`` (N^2 and N^2 m^2, the applied wrench);
* ``- excess_weight * ||tau_request,k - tau_applied,k||^2``: the requested wrench the thrusters did not deliver
  (saturation and lag). It prices the part of the effort metric ``∫ ||tau_request||^2 dt`` that does no work, and
  nothing when the request is met;
* ``- l1_weight * (|p_k - p_d,k| + |ssa(Theta_k - Theta_d,k)|)``;
* ``- log_weight * (log(1 + |e_p|^2 / log_pos_scale^2) + log_att_weight * log(1 + |e_att|^2 / log_att_scale^2))``:
  a robust (Cauchy) tracking loss, quadratic below the scale and logarithmic above it. On ``field`` 99 % of the
  squared position error lies in the saturated approach (a ~3 m initial error), where no controller does better;
  under this loss a 1 m error costs 9.2 per step and a 1 cm error 0.69 (scales 1 cm), so the centimetre tracking
  after the approach carries the learning signal instead of the approach's noise;
* steps with ``t < window_start`` (s) contribute nothing, except to the attitude log term when
  ``att_window_start`` is set: that term counts from ``t = att_window_start`` instead (an attitude error the
  approach leaves behind is then priced where it is made, while the position term still skips the approach).

Once per RL step, ``- rate_weight * hold * ||r_t - r_{t-1}||^2`` prices the change of the held wrench residual
``r`` (normalised, in [-1, 1] per DOF; ``r_{-1}`` = 0 at an episode's start, as the features show it): a
learner from scratch that flips its wrench between the bounds every RL step pays up to ``4 hold`` per DOF.

``divergence_penalty`` is added once on the step that diverges, whatever the weights (``python -m train`` uses
1e5, more than a whole episode's loss: with less, PPO from scratch learned to end its episodes early).
Episodes end (``terminated`` on divergence, ``truncated`` at the duration) inside the hold; the inner steps after
the end are not summed.

Seeds and episode statistics
----------------------------
Both environments take an optional list of episode ``seeds`` (e.g. ``scenario.train_seeds``): successive
episodes use successive seeds (a permutation of the list, drawn from ``seed()``, when ``shuffle=True``);
:meth:`ResidualVecEnv.reset` restarts the list, so evaluations see the same episodes every time.
At the end of each episode ``info["episode_metrics"]`` holds the true position RMSE (m), attitude
RMSE (rad), the applied and requested efforts ``sum ||tau||^2 dt`` (``effort``, ``effort_request``), saturated
fraction, step count and ``residual_flip_rate``: the fraction of RL steps at which an active DOF's wrench residual
changed sign, averaged over those DOFs (about 0.5 for an action that flips every other RL step).
The base command in a terminal observation is the last command applied (the base controller is not
asked about a terminal state).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector.vector_env import AutoresetMode

from agents.residual_features import ResidualConfig, ResidualStepper
from evaluate.metrics.tracking import RunningTrackingMetrics, in_window, tracking_error
from rov_gym import validation
from rov_gym.env import ScenarioAttributes
from rov_gym.scenarios import Scenario
from rov_gym.spaces import OBS_DIM
from rov_gym.vecenv_common import SharedSimulatorVecEnvMethods
from rov_gym.vector_env import ROVTrackVectorEnv

BaseFactory = Callable[[Any], Any]


def feature_space(config: ResidualConfig) -> spaces.Box:
    """The learner's observation space: ``config.feature_dim`` features in ``[-obs_clip, obs_clip]``."""
    c = float(config.obs_clip)
    return spaces.Box(-c, c, shape=(config.feature_dim,), dtype=np.float32)


def residual_action_space(config: ResidualConfig) -> spaces.Box:
    """The learner's action space: the residual of the active DOFs (authority > 0) in ``[-1, 1]``."""
    return spaces.Box(-1.0, 1.0, shape=(config.action_dim,), dtype=np.float32)


def _resolve_base(base: Any, env: Any) -> Any:
    if hasattr(base, "predict"):
        return base
    if callable(base):
        made = base(env)
        if not hasattr(made, "predict"):
            raise TypeError("the base controller factory must return an object with a predict() method")
        return made
    raise TypeError("base must be an object with predict(observation, state, episode_start, deterministic) "
                    f"or a callable env -> such an object, got {type(base).__name__}")


@dataclass(frozen=True)
class RewardShaping:
    """The training reward of the residual environments (module docstring); saved with every training run."""

    reward_scale: float = 1.0
    env_weight: float = 1.0
    effort_weight: float = 0.0
    excess_weight: float = 0.0
    l1_weight: float = 0.0
    log_weight: float = 0.0
    log_pos_scale: float = 0.01
    log_att_scale: float = 0.01
    log_att_weight: float = 1.0
    window_start: float = 0.0
    att_window_start: float | None = None
    divergence_penalty: float = 0.0
    rate_weight: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if f.name == "att_window_start" and self.att_window_start is None:
                continue  # None: the attitude term shares window_start
            positive = f.name in ("reward_scale", "log_pos_scale", "log_att_scale")
            value = validation.real_number(getattr(self, f.name), f"reward shaping {f.name}", minimum=0.0,
                                           strict_minimum=positive)
            object.__setattr__(self, f.name, value)  # frozen dataclass: store the checked float

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> RewardShaping:
        return validation.dataclass_from(cls, dict(d or {}), "RewardShaping")

    def step_reward(self, env_reward: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """The shaped reward of one control step ``(n,)`` (before ``reward_scale``) from the native env's reward
        and info (true ``eta``, ``eta_d``, ``tau_request``, ``tau_applied``, ``diverged``, ``t``)."""
        r = self.env_weight * np.asarray(env_reward, dtype=float)
        if self.effort_weight > 0:
            r = r - self.effort_weight * np.sum(info["tau_applied"] ** 2, axis=1)
        if self.excess_weight > 0:
            r = r - self.excess_weight * np.sum((info["tau_request"] - info["tau_applied"]) ** 2, axis=1)
        if self.l1_weight > 0:
            r = r - self.l1_weight * _l1_error(info["eta"], info["eta_d"])
        att_loss = None  # the attitude log term, when it has its own window
        if self.log_weight > 0:
            e = tracking_error(info["eta"], info["eta_d"])
            pos_loss = np.log1p(np.sum(e[:, :3] ** 2, axis=1) / self.log_pos_scale**2)
            att_term = self.log_att_weight * np.log1p(np.sum(e[:, 3:] ** 2, axis=1) / self.log_att_scale**2)
            if self.att_window_start is None:
                r = r - self.log_weight * (pos_loss + att_term)
            else:
                r, att_loss = r - self.log_weight * pos_loss, self.log_weight * att_term
        if self.window_start > 0:
            r = np.where(in_window(info["t"], self.window_start), r, 0.0)
        if att_loss is not None:
            r = r - np.where(in_window(info["t"], self.att_window_start), att_loss, 0.0)
        if self.divergence_penalty > 0:
            r = r - self.divergence_penalty * np.asarray(info["diverged"], dtype=float)
        return r

    def rate_price(self, residual: np.ndarray, previous: np.ndarray, hold: int) -> np.ndarray:
        """The price of one RL step's change of the held wrench residual, ``(n,)`` (before ``reward_scale``;
        module docstring)."""
        if self.rate_weight <= 0:
            return np.zeros(len(residual))
        return self.rate_weight * hold * np.sum((residual - previous) ** 2, axis=1)


def _l1_error(eta: np.ndarray, eta_d: np.ndarray) -> np.ndarray:
    """``|p - p_d| + |ssa(Theta - Theta_d)|`` per environment, ``(n,)``."""
    e = tracking_error(eta, eta_d)
    return np.linalg.norm(e[:, :3], axis=1) + np.linalg.norm(e[:, 3:], axis=1)


class SeedList:
    """Successive episode seeds from a list (optionally a seeded permutation of it); ``None`` without a list."""

    def __init__(self, seeds: Sequence[int] | None, shuffle: bool) -> None:
        self.seeds = None if seeds is None else [int(s) for s in seeds]
        if self.seeds is not None and len(self.seeds) == 0:
            raise ValueError("seeds must not be empty")
        self.shuffle = shuffle
        self.order: list[int] | None = None
        self.cursor = 0
        self.restart(None)

    def restart(self, seed: int | None) -> None:
        if self.seeds is None:
            return
        if self.shuffle:
            rng = np.random.default_rng(seed)
            self.order = [self.seeds[i] for i in rng.permutation(len(self.seeds))]
        else:
            self.order = list(self.seeds)
        self.cursor = 0

    def next(self) -> int | None:
        if self.order is None:
            return None
        s = self.order[self.cursor % len(self.order)]
        self.cursor += 1
        return s


class ResidualBatch:
    """``n`` residual environments on one native :class:`ROVTrackVectorEnv` (the core of both adapters).

    Args:
        venv: The native vector env (switched to ``autoreset_mode="disabled"``: this class resets).
        base: The base controller, batched, or a callable ``vector_env -> controller``.
        config: A :class:`ResidualConfig` (or a dict of its fields).
    """

    def __init__(self, venv: ROVTrackVectorEnv, base: Any, config: ResidualConfig | dict | None,
                 reward: RewardShaping | dict | None = None) -> None:
        venv.autoreset_mode = AutoresetMode.DISABLED
        venv.metadata = {**venv.metadata, "autoreset_mode": AutoresetMode.DISABLED}
        self.venv = venv
        if base is None:
            raise ValueError("a base controller is required (e.g. agents.make_policy('M4', vector_env))")
        self.stepper = ResidualStepper(_resolve_base(base, venv), config)
        self.config = self.stepper.config
        self.reward = reward if isinstance(reward, RewardShaping) else RewardShaping.from_dict(reward)
        self.n = venv.num_envs
        sc = venv.scenario
        self.stats = RunningTrackingMetrics(self.n, float(venv.dt), {"tc": float(sc.tc), "ss": float(sc.t_ss)})
        self.raw = np.zeros((self.n, OBS_DIM))
        self.reset_info: dict[str, Any] = {}
        self.sign_flips = np.zeros(self.n)  # per episode so far: active DOFs' residual sign changes, RL steps
        self.rl_steps = np.zeros(self.n, dtype=np.int64)

    @property
    def base(self) -> Any:
        return self.stepper.base

    def reset(self, seeds: Sequence[int | None] | None, options: dict[str, Any] | None = None) -> np.ndarray:
        """Start new episodes in every environment with the given per-environment seeds; returns the features."""
        raw, self.reset_info = self.venv.reset(seed=seeds, options=options)
        self.raw = np.asarray(raw, dtype=float)
        for i in range(self.n):
            self.stats.pop(i)
        self.sign_flips[:] = 0.0
        self.rl_steps[:] = 0
        self.stepper.observe(self.raw, np.ones(self.n, dtype=bool))
        return self.stepper.features()

    def step(self, residual: np.ndarray, reset_seeds: Callable[[np.ndarray], Any] | None = None) -> dict[str, Any]:
        """One RL step: ``residual`` held for ``hold`` control steps (or until each episode ends).

        With ``reset_seeds`` (a function ``ended indices -> seeds`` for :meth:`ROVTrackVectorEnv.reset`), ended
        environments start their next episode at once (same-step reset); without it they wait for :meth:`reset`.
        Returns a dict: ``features`` (after the step and any reset), ``terminal_features`` (of ended episodes:
        last state, last base command applied, residual), ``reward`` (float64), ``terminated``, ``truncated``,
        ``done``, ``info`` (the native env's info after the last inner step) and ``episode_metrics`` (per ended
        environment).
        """
        n, cfg, stepper = self.n, self.config, self.stepper
        previous = stepper.residual.copy()
        stepper.hold(np.asarray(residual, dtype=float).reshape(n, -1))
        dofs = cfg.active_dofs
        self.sign_flips += np.sum(stepper.residual[:, dofs] * previous[:, dofs] < 0.0, axis=1)
        self.rl_steps += 1
        alive = np.ones(n, dtype=bool)
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        total = -self.reward.rate_price(stepper.residual, previous, cfg.hold)
        final_raw = np.zeros((n, OBS_DIM))
        final_base = np.zeros((n, 6))
        none = np.zeros(n, dtype=bool)
        info: dict[str, Any] = {}
        for k in range(cfg.hold):
            if k > 0:
                stepper.observe(self.raw, none)
            raw, r, term, trunc, info = self.venv.step(stepper.act())
            self.raw = np.asarray(raw, dtype=float)
            total += np.where(alive, self.reward.step_reward(r, info), 0.0)
            self.stats.add(alive, info["eta"], info["eta_d"], info["tau_request"], info["tau_applied"],
                           info["saturated"], info["t"])
            ended = alive & (term | trunc)
            if ended.any():
                terminated |= ended & term
                truncated |= ended & trunc & ~term
                final_raw[ended] = self.raw[ended]
                final_base[ended] = stepper.base_action[ended]
                alive &= ~ended
                if not alive.any():
                    break
        done = ~alive
        idx = np.flatnonzero(done)
        metrics = {int(i): self._episode_metrics(int(i)) for i in idx}
        terminal = stepper.terminal_features(final_raw[idx], final_base[idx], idx)
        if reset_seeds is not None and done.any():
            raw, _ = self.venv.reset(seed=reset_seeds(idx), options={"reset_mask": done})
            self.raw = np.asarray(raw, dtype=float)
            stepper.observe(self.raw, done)
        elif alive.any():
            stepper.observe(self.raw, none)
        return {"features": stepper.features(), "terminal_features": terminal,
                "reward": self.reward.reward_scale * total, "terminated": terminated, "truncated": truncated,
                "done": done, "info": info, "episode_metrics": metrics}

    def _episode_metrics(self, i: int) -> dict[str, float]:
        """Environment ``i``'s episode figures (its statistics restart)."""
        out = self.stats.pop(i)
        n_dofs = max(self.config.residual_dim, 1)
        out["residual_flip_rate"] = float(self.sign_flips[i] / (max(int(self.rl_steps[i]), 1) * n_dofs))
        self.sign_flips[i], self.rl_steps[i] = 0.0, 0
        return out


# ---------------------------------------------------------------------------------------------- single env
class ResidualEnv(ScenarioAttributes, gym.Env):
    """One ``ROVTrack-v0`` with a base controller inside and a held, bounded residual as the action
    (the ``N = 1`` case of :class:`ResidualBatch`).

    Args:
        base: The base controller (``predict`` on raw observations), or a callable ``env -> controller``
            (called with the inner one-environment :class:`ROVTrackVectorEnv`).
        config: A :class:`ResidualConfig` (or a dict of its fields).
        reward: A :class:`RewardShaping` (or a dict of its fields); default ``ROVTrack-v0``'s reward.
        seeds: Optional episode seeds used by ``reset()`` without a seed (see the module docstring).
        shuffle: Permute ``seeds`` (with the first ``reset(seed=...)`` seed).
        scenario, **env_kwargs: For building the inner env (``scenario="field"``, overrides...).
    """

    metadata = {"render_modes": []}

    def __init__(self, base: Any = None, config: ResidualConfig | dict | None = None, *,
                 reward: RewardShaping | dict | None = None, seeds: Sequence[int] | None = None,
                 shuffle: bool = False, scenario: str | Scenario = "field", **env_kwargs: Any) -> None:
        self.batch = ResidualBatch(ROVTrackVectorEnv(1, scenario=scenario, autoreset_mode="disabled", **env_kwargs),
                                   base, config, reward)
        self.inner = self.batch.venv
        self.config = self.batch.config
        self.observation_space = feature_space(self.config)
        self.action_space = residual_action_space(self.config)
        self._seeds = SeedList(seeds, shuffle)
        self._seeded = False
        self._needs_reset = True

    # The scenario attributes a script or controller reads (scenario, vehicle, dt, tc, action_scale...) are the
    # inner simulator's (ScenarioAttributes reads ``self.sim``).
    @property
    def sim(self) -> Any:
        return self.inner.sim

    @property
    def base(self) -> Any:
        return self.batch.base

    @property
    def raw_observation(self) -> np.ndarray:
        """The inner environment's last (31,) observation."""
        return self.batch.raw[0].copy()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None and not self._seeded:
            self._seeds.restart(seed)
            self._seeded = True
        if seed is None:
            seed = self._seeds.next()
        features = self.batch.reset(None if seed is None else [seed], options)
        self._needs_reset = False
        info = {k: v[0] for k, v in self.batch.reset_info.items() if not k.startswith("_")}
        info["episode_seed"] = seed
        return features[0], info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (and after an episode ends)")
        out = self.batch.step(np.asarray(action, dtype=float).reshape(1, -1))
        info = {k: v[0] for k, v in out["info"].items() if not k.startswith("_")}
        features = out["features"][0]
        if out["done"][0]:
            info["episode_metrics"] = out["episode_metrics"][0]
            features = out["terminal_features"][0]
            self._needs_reset = True
        return features, float(out["reward"][0]), bool(out["terminated"][0]), bool(out["truncated"][0]), info


# ---------------------------------------------------------------------------------------------- vector env
try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv as _SB3VecEnv
except ImportError:  # pragma: no cover - SB3 is the ``rl`` extra
    _SB3VecEnv = object  # type: ignore[assignment,misc]


class ResidualVecEnv(SharedSimulatorVecEnvMethods, _SB3VecEnv):  # type: ignore[misc,valid-type]
    """N residual environments on one native :class:`ROVTrackVectorEnv`, as an SB3 ``VecEnv`` (same-step reset).

    Args:
        num_envs: Number of environments, or an existing :class:`ROVTrackVectorEnv` (switched to
            ``autoreset_mode="disabled"``; this class resets finished environments itself).
        base: The base controller, batched (``predict`` on ``(n, 31)`` with ``episode_start`` of
            shape ``(n,)``, per-environment state), or a callable ``vector_env -> controller``.
        config: A :class:`ResidualConfig` (or a dict of its fields).
        reward: A :class:`RewardShaping` (or a dict of its fields); default ``ROVTrack-v0``'s reward.
        seeds: Optional list of episode seeds (e.g. ``scenario.train_seeds``); without it,
            environment ``i`` is seeded ``seed() + i`` once and continues its generator.
        shuffle: Draw the seeds in a permutation fixed by ``seed()``.
        scenario, **env_kwargs: For building the native vector env.

    Requires ``stable-baselines3`` (the ``rl`` extra).
    """

    def __init__(self, num_envs: int | ROVTrackVectorEnv = 1, base: Any = None,
                 config: ResidualConfig | dict | None = None, *, reward: RewardShaping | dict | None = None,
                 seeds: Sequence[int] | None = None, shuffle: bool = False, scenario: str | Scenario = "field",
                 **env_kwargs: Any) -> None:
        if _SB3VecEnv is object:  # pragma: no cover
            raise ImportError("ResidualVecEnv needs stable-baselines3 (pip install 'rovtrack[rl]')")
        if isinstance(num_envs, ROVTrackVectorEnv):
            if env_kwargs:
                raise ValueError("pass either an existing ROVTrackVectorEnv or construction kwargs, not both")
            venv = num_envs
        else:
            venv = ROVTrackVectorEnv(int(num_envs), scenario=scenario, autoreset_mode="disabled", **env_kwargs)
        self.batch = ResidualBatch(venv, base, config, reward)
        self.venv = venv
        self.config = self.batch.config
        super().__init__(venv.num_envs, feature_space(self.config), residual_action_space(self.config))
        self._seed_list = SeedList(seeds, shuffle)
        self._episode_seeds: list[int | None] = [None] * venv.num_envs
        self._ended_seeds: list[int | None] = []
        self._actions: np.ndarray | None = None
        self._started = False
        self._resume_state: dict[str, Any] | None = None

    # Attributes controllers and scripts read (scenario, vehicle, dt, tc, action_scale...) pass through.
    def __getattr__(self, name: str) -> Any:
        if name.startswith("_") or name in ("venv", "batch", "config"):
            raise AttributeError(name)
        return getattr(self.venv, name)

    @property
    def base(self) -> Any:
        return self.batch.base

    @property
    def raw_observations(self) -> np.ndarray:
        """The native environments' last ``(n, 31)`` observations."""
        return self.batch.raw.copy()

    @property
    def episode_seeds(self) -> list[int | None]:
        """The seed of each environment's current episode (``None`` when not seeded from a list)."""
        return list(self._episode_seeds)

    def schedule_state(self) -> dict[str, Any]:
        """Where the training-seed schedule stands: the seed of every environment's current episode and how
        many seeds were drawn from the (seeded) permutation. :meth:`resume_schedule` continues from it."""
        return {"episode_seeds": [None if s is None else int(s) for s in self._episode_seeds],
                "drawn": int(self._seed_list.cursor)}

    def resume_schedule(self, state: dict[str, Any]) -> None:
        """Make the next :meth:`reset` continue a :meth:`schedule_state`: every environment restarts the episode
        it was in (same seed), and later episodes take the seeds that came next. Needs the same ``seed()`` and
        seed list as the run that saved it."""
        seeds = list(state["episode_seeds"])
        if len(seeds) != self.num_envs:
            raise ValueError(f"a training-seed schedule of {len(seeds)} environments cannot resume "
                             f"{self.num_envs} environments")
        self._resume_state = {"episode_seeds": seeds, "drawn": int(state["drawn"])}

    def reset(self) -> np.ndarray:
        n = self.num_envs
        seed0 = self._seeds[0] if self._seeds and self._seeds[0] is not None else None
        resume, self._resume_state = self._resume_state, None
        if resume is not None and self._seed_list.seeds is not None:
            self._seed_list.restart(seed0)
            self._seed_list.cursor = resume["drawn"]
            seeds: Any = resume["episode_seeds"]
        elif self._seed_list.seeds is not None:
            self._seed_list.restart(seed0)
            seeds = [self._seed_list.next() for _ in range(n)]
        else:
            seeds = None if seed0 is None else [int(seed0) + i for i in range(n)]
        self._episode_seeds = list(seeds) if seeds is not None else [None] * n
        features = self.batch.reset(seeds)
        self._reset_seeds()
        self._reset_options()
        self._started = True
        return features

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        out = self.batch.step(np.asarray(self._actions, dtype=float).reshape(self.num_envs, -1), self._next_seeds)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for j, i in enumerate(np.flatnonzero(out["done"])):
            infos[i] = {"terminal_observation": out["terminal_features"][j],
                        "TimeLimit.truncated": bool(out["truncated"][i]),
                        "episode_metrics": out["episode_metrics"][int(i)], "episode_seed": self._ended_seeds[j]}
        return out["features"], out["reward"].astype(np.float32), out["done"], infos

    def _next_seeds(self, idx: np.ndarray) -> list[int | None] | None:
        """Seeds of the next episodes of the ended environments ``idx`` (drawn in index order)."""
        self._ended_seeds = [self._episode_seeds[i] for i in idx]
        if self._seed_list.seeds is None:
            return None
        seeds: list[int | None] = [0] * self.num_envs
        for i in idx:
            seeds[i] = self._episode_seeds[i] = self._seed_list.next()
        return seeds

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        if attr_name in ("render_mode",):
            return [None for _ in self._get_indices(indices)]
        target = self if attr_name in ("config", "base") else self.venv
        return [getattr(target, attr_name) for _ in self._get_indices(indices)]
