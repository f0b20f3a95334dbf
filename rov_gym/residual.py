"""Residual reinforcement learning on ``ROVTrack-v0``: a base controller plus a learned, bounded correction.

The base controller (M4 in this project; any object with SB3's ``predict(observation, state=None,
episode_start=None, deterministic=True) -> (action, state)`` on raw ``(31,)`` / ``(n, 31)`` observations)
runs **inside** the environment at the simulator's control rate (``env.dt``). The learner's action
``r in [-1, 1]^6`` is held for ``hold`` control steps (one RL step) and added to the base command::

    a_k = clip(a_base(obs_k) + authority * r, -1, 1)        (normalised wrench, per DOF)

so ``authority`` is the residual's reach as a fraction of the actuator's wrench range
(``env.action_scale``) per DOF (Silver et al. 2018, *Residual Policy Learning*). With ``r = 0`` the
environment runs the base controller exactly; the base controller's per-environment state (M4's
adaptive weights) is reset through ``episode_start`` at every episode start. This module never
imports :mod:`agents`: the caller passes the base controller in.

Learner observation (:func:`residual_features`, ``float32``, :data:`FEATURE_DIM` = 39 values)
--------------------------------------------------------------------------------------------
All in the body frame (``R`` = body-to-NED rotation, ``T`` = Euler-rate matrix, ``T^-1`` maps Euler rates
to body rates and is never singular):

====== ===================================================================== ============
slice  feature                                                               map
====== ===================================================================== ============
0:3    position error ``R^T (p - p_d)``                                      symlog, 0.05 m
3:6    attitude error ``T^-1 ssa(Theta - Theta_d)``                          symlog, 0.02 rad
6:9    linear velocity error ``v - R^T p_d_dot``                             symlog, 0.05 m/s
9:12   angular velocity error ``omega - T^-1 Theta_d_dot``                   symlog, 0.05 rad/s
12:15  reference velocity ``R^T p_d_dot`` (feed-forward)                     symlog, 0.1 m/s
15:18  reference angular velocity ``T^-1 Theta_d_dot``                       symlog, 0.1 rad/s
18:21  reference acceleration ``R^T p_d_ddot``                               symlog, 0.01 m/s^2
21:24  reference angular acceleration ``T^-1 Theta_d_ddot``                  symlog, 0.01 rad/s^2
24:27  gravity direction in the body frame ``R^T e_z``                       as is
27:33  the base controller's command (normalised, in [-1, 1])                as is
33:39  the previous residual ``r`` (in [-1, 1])                              as is
====== ===================================================================== ============

``symlog(x; s) = sign(x) log(1 + |x| / s)``: linear below the scale ``s``, logarithmic above, so that
errors from a millimetre to metres (the ``field`` scenario starts about 3 m off) stay O(1); every
feature is finally clipped to ``[-obs_clip, obs_clip]``. The scales are fixed (in
:class:`ResidualConfig`) rather than running statistics, so a saved policy needs nothing else.
Observations are built from the (noisy) measured observation the base controller sees.

The base command in the observation is the one the next control step will apply. At the end of an
episode (``terminal_observation``) it is the last command applied, since the base controller is not
called on a terminal state.

Reward
------
``reward_scale * sum_k r_k`` over the ``hold`` inner steps, ``r_k`` being ``ROVTrack-v0``'s reward
``-(|e_p|^2 + |e_att|^2 + w_effort |a_k|^2)`` (true state, ``a_k`` the *total* normalised action) and
its divergence penalty; ``- effort_weight * sum_k ||tau_applied,k||^2`` (N^2 and N^2 m^2, the applied
wrench whose integral is the control-effort metric) is added when ``effort_weight > 0``: a price on effort
(``2e-4`` makes 10 % of M4's effort on ``field`` cost about as much as 10 % of its squared error); and
``- l1_weight * sum_k (|p_k - p_d,k| + |ssa(Theta_k - Theta_d,k)|)`` when ``l1_weight > 0``: the squared error is
dominated by the first seconds of an episode (a ~3 m initial error on ``field``), and the L1 term keeps a
learning signal for the centimetre errors that follow. Episodes end (``terminated`` on divergence,
``truncated`` at the duration) inside the hold; the inner steps after the end are not summed.

Classes
-------
* :class:`ResidualEnv`: one environment (``gymnasium.Env``, passes SB3's and Gymnasium's ``check_env``).
* :class:`ResidualVecEnv`: N environments on the native :class:`~rov_gym.vector_env.ROVTrackVectorEnv`
  behind SB3's ``VecEnv`` interface (same-step autoreset, ``terminal_observation``,
  ``TimeLimit.truncated``); the base controller is called once per control step on the whole batch.

Both take an optional list of episode ``seeds`` (e.g. ``scenario.train_seeds``): successive episodes
use successive seeds (a permutation of the list, drawn from ``seed()``, when ``shuffle=True``);
:meth:`ResidualVecEnv.reset` restarts the list, so evaluations see the same episodes every time.
At the end of each episode ``info["episode_metrics"]`` holds the true position RMSE (m), attitude
RMSE (rad), control effort ``sum ||tau_applied||^2 dt``, saturated fraction and step count.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rov_gym._vecenv_common import SharedSimulatorVecEnvMethods
from rov_gym.env import ROVTrackEnv
from rov_gym.kinematics import rotation_matrix, ssa
from rov_gym.scenarios import Scenario
from rov_gym.spaces import OBS_DIM
from rov_gym.vector_env import ROVTrackVectorEnv

FEATURE_DIM = 39
#: Feature names, in order (see the module docstring).
FEATURE_NAMES = tuple(
    [f"e_p_b_{c}" for c in "xyz"] + [f"e_att_b_{c}" for c in "pqr"] + [f"e_v_b_{c}" for c in "uvw"]
    + [f"e_w_b_{c}" for c in "pqr"] + [f"v_d_b_{c}" for c in "uvw"] + [f"w_d_b_{c}" for c in "pqr"]
    + [f"a_d_b_{c}" for c in "xyz"] + [f"alpha_d_b_{c}" for c in "pqr"] + [f"g_b_{c}" for c in "xyz"]
    + [f"base_{c}" for c in ("X", "Y", "Z", "K", "M", "N")] + [f"prev_res_{c}" for c in ("X", "Y", "Z", "K", "M", "N")]
)

BaseFactory = Callable[[Any], Any]


@dataclass(frozen=True)
class ResidualConfig:
    """How the residual is applied, observed and rewarded (saved with every trained policy).

    Attributes:
        authority: Residual reach per DOF as a fraction of the actuator's wrench range
            (``env.action_scale``): a scalar or 6 values in ``(0, 2]``.
        hold: Control steps per RL step (the residual is held over them), >= 1.
        reward_scale: Multiplies the summed inner rewards.
        effort_weight: Price (1/N^2) on the applied wrench ``||tau_applied||^2`` per control step (module docstring).
        l1_weight: Weight of an extra ``-(|e_p| + |e_att|)`` term per control step (true state; module docstring).
        pos_scale, att_scale, lin_vel_scale, ang_vel_scale, ref_lin_vel_scale, ref_ang_vel_scale,
        ref_lin_acc_scale, ref_ang_acc_scale: Scales ``s`` of the symlog features.
        obs_clip: Features are clipped to ``[-obs_clip, obs_clip]``.
    """

    authority: float | tuple[float, ...] = 0.3
    hold: int = 5
    reward_scale: float = 1.0
    effort_weight: float = 0.0
    l1_weight: float = 0.0
    pos_scale: float = 0.05
    att_scale: float = 0.02
    lin_vel_scale: float = 0.05
    ang_vel_scale: float = 0.05
    ref_lin_vel_scale: float = 0.1
    ref_ang_vel_scale: float = 0.1
    ref_lin_acc_scale: float = 0.01
    ref_ang_acc_scale: float = 0.01
    obs_clip: float = 10.0

    def __post_init__(self) -> None:
        auth = np.broadcast_to(np.asarray(self.authority, dtype=float), (6,))
        if not (np.all(np.isfinite(auth)) and np.all(auth > 0) and np.all(auth <= 2)):
            raise ValueError(f"authority must be in (0, 2] (scalar or 6 values), got {self.authority!r}")
        if isinstance(self.authority, (list, tuple, np.ndarray)):
            object.__setattr__(self, "authority", tuple(float(a) for a in auth))
        if int(self.hold) != self.hold or self.hold < 1:
            raise ValueError(f"hold must be an integer >= 1, got {self.hold!r}")
        object.__setattr__(self, "hold", int(self.hold))
        for f in dataclasses.fields(self):
            if f.name in ("authority", "hold"):
                continue
            v = float(getattr(self, f.name))
            if not np.isfinite(v) or v < 0 or (v == 0 and f.name not in ("effort_weight", "l1_weight")):
                raise ValueError(f"{f.name} must be finite and > 0 (effort_weight, l1_weight >= 0), got {v!r}")

    @property
    def authority_vector(self) -> np.ndarray:
        """``authority`` as a ``(6,)`` float array."""
        return np.broadcast_to(np.asarray(self.authority, dtype=float), (6,)).copy()

    def as_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        if isinstance(d["authority"], tuple):
            d["authority"] = list(d["authority"])
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> ResidualConfig:
        d = dict(d or {})
        if isinstance(d.get("authority"), list):
            d["authority"] = tuple(d["authority"])
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"unknown ResidualConfig field(s) {unknown}; valid: {sorted(names)}")
        return cls(**d)


# ---------------------------------------------------------------------------------------------- features
def _symlog(x: np.ndarray, scale: float) -> np.ndarray:
    return np.sign(x) * np.log1p(np.abs(x) / scale)


def _rotate_in(R: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``R^T x`` for batches ``(n, 3, 3)``, ``(n, 3)``."""
    return np.einsum("nji,nj->ni", R, x)


def _euler_rate_to_body(phi: np.ndarray, theta: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``T(phi, theta)^-1 x``: ``[[1, 0, -s_theta], [0, c_phi, c_theta s_phi], [0, -s_phi, c_theta c_phi]] x``."""
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    return np.stack([x[:, 0] - st * x[:, 2], cf * x[:, 1] + ct * sf * x[:, 2], -sf * x[:, 1] + ct * cf * x[:, 2]],
                    axis=-1)


def residual_features(observation: np.ndarray, base_action: np.ndarray, prev_residual: np.ndarray,
                      config: ResidualConfig | None = None) -> np.ndarray:
    """The learner's observation (module docstring) from raw observations ``(31,)``/``(n, 31)``, the base
    controller's normalised command ``(6,)``/``(n, 6)`` and the previous residual ``(6,)``/``(n, 6)``.

    Returns ``float32`` ``(39,)`` or ``(n, 39)``.
    """
    cfg = config or ResidualConfig()
    obs = np.asarray(observation, dtype=float)
    single = obs.ndim == 1
    obs = np.atleast_2d(obs)
    if obs.shape[-1] != OBS_DIM:
        raise ValueError(f"observation must have last dimension {OBS_DIM}, got shape {np.shape(observation)}")
    n = obs.shape[0]
    base = np.broadcast_to(np.asarray(base_action, dtype=float).reshape(-1, 6), (n, 6))
    prev = np.broadcast_to(np.asarray(prev_residual, dtype=float).reshape(-1, 6), (n, 6))
    eta, nu = obs[:, 0:6], obs[:, 6:12]
    eta_d, eta_d_dot, eta_d_ddot = obs[:, 12:18], obs[:, 18:24], obs[:, 24:30]
    phi, theta, psi = eta[:, 3], eta[:, 4], eta[:, 5]
    R = rotation_matrix(phi, theta, psi)
    e_att = ssa(eta[:, 3:] - eta_d[:, 3:])
    v_d = _rotate_in(R, eta_d_dot[:, :3])
    w_d = _euler_rate_to_body(phi, theta, eta_d_dot[:, 3:])
    out = np.empty((n, FEATURE_DIM))
    out[:, 0:3] = _symlog(_rotate_in(R, eta[:, :3] - eta_d[:, :3]), cfg.pos_scale)
    out[:, 3:6] = _symlog(_euler_rate_to_body(phi, theta, e_att), cfg.att_scale)
    out[:, 6:9] = _symlog(nu[:, :3] - v_d, cfg.lin_vel_scale)
    out[:, 9:12] = _symlog(nu[:, 3:] - w_d, cfg.ang_vel_scale)
    out[:, 12:15] = _symlog(v_d, cfg.ref_lin_vel_scale)
    out[:, 15:18] = _symlog(w_d, cfg.ref_ang_vel_scale)
    out[:, 18:21] = _symlog(_rotate_in(R, eta_d_ddot[:, :3]), cfg.ref_lin_acc_scale)
    out[:, 21:24] = _symlog(_euler_rate_to_body(phi, theta, eta_d_ddot[:, 3:]), cfg.ref_ang_acc_scale)
    out[:, 24:27] = R[:, 2, :]  # R^T e_z: the third row of R
    out[:, 27:33] = base
    out[:, 33:39] = prev
    np.clip(out, -cfg.obs_clip, cfg.obs_clip, out=out)
    out = out.astype(np.float32)
    return out[0] if single else out


def combine_actions(base_action: np.ndarray, residual: np.ndarray, authority: np.ndarray) -> np.ndarray:
    """``clip(base + authority * clip(residual, -1, 1), -1, 1)``, computed in float64 and returned as ``float32``
    (the dtype of the action space and of the agents' actions): exactly ``base`` for a zero residual."""
    res = np.clip(np.asarray(residual, dtype=float), -1.0, 1.0)
    return np.clip(np.asarray(base_action, dtype=float) + authority * res, -1.0, 1.0).astype(np.float32)


def feature_space(config: ResidualConfig) -> spaces.Box:
    c = float(config.obs_clip)
    return spaces.Box(-c, c, shape=(FEATURE_DIM,), dtype=np.float32)


def residual_action_space() -> spaces.Box:
    return spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float32)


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


def _l1_error(eta: np.ndarray, eta_d: np.ndarray) -> np.ndarray:
    """``|p - p_d| + |ssa(Theta - Theta_d)|`` per environment, ``(n,)``."""
    e = eta - eta_d
    return np.linalg.norm(e[:, :3], axis=1) + np.linalg.norm(ssa(e[:, 3:]), axis=1)


class _EpisodeStats:
    """Per-environment running sums for ``info["episode_metrics"]``."""

    def __init__(self, n: int, dt: float) -> None:
        self.dt = dt
        self.e_p2 = np.zeros(n)
        self.e_a2 = np.zeros(n)
        self.effort = np.zeros(n)
        self.sat = np.zeros(n)
        self.steps = np.zeros(n, dtype=np.int64)

    def add(self, alive: np.ndarray, eta: np.ndarray, eta_d: np.ndarray, tau: np.ndarray, sat: np.ndarray) -> None:
        e = eta - eta_d
        e_att = ssa(e[:, 3:])
        self.e_p2 += np.where(alive, np.sum(e[:, :3] ** 2, axis=1), 0.0)
        self.e_a2 += np.where(alive, np.sum(e_att**2, axis=1), 0.0)
        self.effort += np.where(alive, np.sum(tau**2, axis=1) * self.dt, 0.0)
        self.sat += np.where(alive, sat, 0.0)
        self.steps += alive

    def pop(self, i: int) -> dict[str, float]:
        k = max(int(self.steps[i]), 1)
        out = {"pos_rmse": float(np.sqrt(self.e_p2[i] / k)), "att_rmse": float(np.sqrt(self.e_a2[i] / k)),
               "effort": float(self.effort[i]), "saturated_fraction": float(self.sat[i] / k),
               "steps": int(self.steps[i])}
        self.e_p2[i] = self.e_a2[i] = self.effort[i] = self.sat[i] = 0.0
        self.steps[i] = 0
        return out


class _SeedList:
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


# ---------------------------------------------------------------------------------------------- single env
class ResidualEnv(gym.Env):
    """One ``ROVTrack-v0`` with a base controller inside and a held, bounded residual as the action.

    Args:
        env: A :class:`~rov_gym.env.ROVTrackEnv` (wrapped or not), or ``None`` to build one from
            ``scenario`` and ``env_kwargs``.
        base: The base controller (``predict`` on raw observations), or a callable ``env -> controller``
            (called with the inner ``ROVTrackEnv``). It must serve this environment only.
        config: A :class:`ResidualConfig` (or a dict of its fields).
        seeds: Optional episode seeds used by ``reset()`` without a seed (see the module docstring).
        shuffle: Permute ``seeds`` (with the first ``reset(seed=...)`` seed).
        scenario, **env_kwargs: For building the inner env (``scenario="field"``, overrides...).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(self, env: gym.Env | None = None, base: Any = None, config: ResidualConfig | dict | None = None, *,
                 seeds: Sequence[int] | None = None, shuffle: bool = False, scenario: str | Scenario = "field",
                 render_mode: str | None = None, **env_kwargs: Any) -> None:
        if env is None:
            env = ROVTrackEnv(scenario, render_mode=render_mode, **env_kwargs)
        elif env_kwargs:
            raise ValueError("pass either an environment or construction kwargs, not both")
        self.env = env
        self.inner = env.unwrapped
        if base is None:
            raise ValueError("a base controller is required (e.g. agents.make_policy('M4', env))")
        self.base = _resolve_base(base, self.inner)
        self.config = config if isinstance(config, ResidualConfig) else ResidualConfig.from_dict(config)
        self.render_mode = getattr(env, "render_mode", None)
        self.observation_space = feature_space(self.config)
        self.action_space = residual_action_space()
        self._authority = self.config.authority_vector
        self._seeds = _SeedList(seeds, shuffle)
        self._seeded = False
        self._scale = np.asarray(self.inner.action_scale, dtype=float)
        self._raw: np.ndarray | None = None
        self._base_action = np.zeros(6)
        self._prev = np.zeros(6)
        self._base_state: Any = None
        self._stats = _EpisodeStats(1, float(self.inner.dt))

    # Pass-through attributes a script or controller may read.
    @property
    def scenario(self) -> Scenario:
        return self.inner.scenario

    @property
    def dt(self) -> float:
        """Control period of the inner environment (s); one RL step lasts ``hold * dt``."""
        return float(self.inner.dt)

    @property
    def vehicle(self) -> Any:
        return self.inner.vehicle

    @property
    def tc(self) -> float:
        return float(self.inner.tc)

    @property
    def action_scale(self) -> np.ndarray:
        """The inner environment's wrench per unit action (the residual's authority is a fraction of it)."""
        return np.asarray(self.inner.action_scale, dtype=float).copy()

    @property
    def raw_observation(self) -> np.ndarray:
        """The inner environment's last (31,) observation."""
        return self._raw.copy()

    def _base_predict(self, raw: np.ndarray, start: bool) -> np.ndarray:
        action, self._base_state = self.base.predict(raw, state=self._base_state,
                                                     episode_start=np.array([start]), deterministic=True)
        return np.asarray(action, dtype=float).reshape(6)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None and not self._seeded:
            self._seeds.restart(seed)
            self._seeded = True
        if seed is None:
            seed = self._seeds.next()
        raw, info = self.env.reset(seed=seed, options=options)
        self._raw = np.asarray(raw, dtype=float)
        self._base_state = None
        self._base_action = self._base_predict(self._raw, True)
        self._prev = np.zeros(6)
        self._stats.pop(0)
        info = dict(info)
        info["episode_seed"] = seed
        return residual_features(self._raw, self._base_action, self._prev, self.config), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._raw is None:
            raise RuntimeError("call reset() before step()")
        res = np.clip(np.asarray(action, dtype=float).reshape(6), -1.0, 1.0)
        cfg = self.config
        total = 0.0
        terminated = truncated = False
        info: dict[str, Any] = {}
        one = np.ones(1, dtype=bool)
        for k in range(cfg.hold):
            if k > 0:
                self._base_action = self._base_predict(self._raw, False)
            a = combine_actions(self._base_action, res, self._authority)
            raw, r, terminated, truncated, info = self.env.step(a)
            self._raw = np.asarray(raw, dtype=float)
            total += float(r)
            if cfg.effort_weight > 0:
                total -= cfg.effort_weight * float(np.sum(info["tau_applied"] ** 2))
            if cfg.l1_weight > 0:
                total -= cfg.l1_weight * float(_l1_error(info["eta"][None], info["eta_d"][None])[0])
            self._stats.add(one, info["eta"][None], info["eta_d"][None], info["tau_applied"][None],
                            np.array([info["saturated"]]))
            if terminated or truncated:
                break
        if not (terminated or truncated):
            self._base_action = self._base_predict(self._raw, False)
        else:
            info = {**info, "episode_metrics": self._stats.pop(0)}
        self._prev = res
        obs = residual_features(self._raw, self._base_action, self._prev, cfg)
        return obs, cfg.reward_scale * total, bool(terminated), bool(truncated), info

    def render(self) -> np.ndarray | None:
        return self.env.render()

    def close(self) -> None:
        self.env.close()


# ---------------------------------------------------------------------------------------------- vector env
try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv as _SB3VecEnv
except ImportError:  # pragma: no cover - SB3 is the ``rl`` extra
    _SB3VecEnv = object  # type: ignore[assignment,misc]


class ResidualVecEnv(SharedSimulatorVecEnvMethods, _SB3VecEnv):  # type: ignore[misc,valid-type]
    """N residual environments on one native :class:`ROVTrackVectorEnv`, as an SB3 ``VecEnv``.

    Args:
        num_envs: Number of environments, or an existing :class:`ROVTrackVectorEnv` (switched to
            ``autoreset_mode="disabled"``; this class resets finished environments itself).
        base: The base controller, batched (``predict`` on ``(n, 31)`` with ``episode_start`` of
            shape ``(n,)``, per-environment state), or a callable ``vector_env -> controller``.
        config: A :class:`ResidualConfig` (or a dict of its fields).
        seeds: Optional list of episode seeds (e.g. ``scenario.train_seeds``); without it,
            environment ``i`` is seeded ``seed() + i`` once and continues its generator.
        shuffle: Draw the seeds in a permutation fixed by ``seed()``.
        scenario, **env_kwargs: For building the native vector env.

    Requires ``stable-baselines3`` (the ``rl`` extra).
    """

    def __init__(self, num_envs: int | ROVTrackVectorEnv = 1, base: Any = None,
                 config: ResidualConfig | dict | None = None, *, seeds: Sequence[int] | None = None,
                 shuffle: bool = False, scenario: str | Scenario = "field", **env_kwargs: Any) -> None:
        if _SB3VecEnv is object:  # pragma: no cover
            raise ImportError("ResidualVecEnv needs stable-baselines3 (pip install 'rovtrack[rl]')")
        if isinstance(num_envs, ROVTrackVectorEnv):
            if env_kwargs:
                raise ValueError("pass either an existing ROVTrackVectorEnv or construction kwargs, not both")
            venv = num_envs
        else:
            venv = ROVTrackVectorEnv(int(num_envs), scenario=scenario, autoreset_mode="disabled", **env_kwargs)
        from gymnasium.vector.vector_env import AutoresetMode

        venv.autoreset_mode = AutoresetMode.DISABLED
        venv.metadata = {**venv.metadata, "autoreset_mode": AutoresetMode.DISABLED}
        self.venv = venv
        if base is None:
            raise ValueError("a base controller is required (e.g. agents.make_policy('M4', vector_env))")
        self.base = _resolve_base(base, venv)
        self.config = config if isinstance(config, ResidualConfig) else ResidualConfig.from_dict(config)
        super().__init__(venv.num_envs, feature_space(self.config), residual_action_space())
        n = venv.num_envs
        self._authority = self.config.authority_vector
        self._scale = np.asarray(venv.action_scale, dtype=float)
        self._seed_list = _SeedList(seeds, shuffle)
        self._episode_seeds: list[int | None] = [None] * n
        self._raw = np.zeros((n, OBS_DIM))
        self._base_action = np.zeros((n, 6))
        self._prev = np.zeros((n, 6))
        self._base_state: Any = None
        self._stats = _EpisodeStats(n, float(venv.dt))
        self._actions: np.ndarray | None = None
        self._started = False

    # Attributes controllers and scripts read (scenario, vehicle, dt, tc, action_scale...) pass through.
    def __getattr__(self, name: str) -> Any:
        if name.startswith("_") or name in ("venv", "base", "config"):
            raise AttributeError(name)
        return getattr(self.venv, name)

    @property
    def raw_observations(self) -> np.ndarray:
        """The native environments' last ``(n, 31)`` observations."""
        return self._raw.copy()

    @property
    def episode_seeds(self) -> list[int | None]:
        """The seed of each environment's current episode (``None`` when not seeded from a list)."""
        return list(self._episode_seeds)

    def _base_predict(self, start: np.ndarray) -> np.ndarray:
        action, self._base_state = self.base.predict(self._raw, state=self._base_state, episode_start=start,
                                                     deterministic=True)
        return np.asarray(action, dtype=float).reshape(self.num_envs, 6)

    def _features(self, raw: np.ndarray, base: np.ndarray, prev: np.ndarray) -> np.ndarray:
        return residual_features(raw, base, prev, self.config)

    def reset(self) -> np.ndarray:
        n = self.num_envs
        seed0 = self._seeds[0] if self._seeds and self._seeds[0] is not None else None
        if self._seed_list.seeds is not None:
            self._seed_list.restart(seed0)
            seeds: Any = [self._seed_list.next() for _ in range(n)]
        else:
            seeds = None if seed0 is None else [int(seed0) + i for i in range(n)]
        self._episode_seeds = list(seeds) if seeds is not None else [None] * n
        raw, _ = self.venv.reset(seed=seeds)
        self._raw = np.asarray(raw, dtype=float)
        self._base_state = None
        self._base_action = self._base_predict(np.ones(n, dtype=bool))
        self._prev = np.zeros((n, 6))
        for i in range(n):
            self._stats.pop(i)
        self._reset_seeds()
        self._reset_options()
        self._started = True
        return self._features(self._raw, self._base_action, self._prev)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        n, cfg = self.num_envs, self.config
        res = np.clip(np.asarray(self._actions, dtype=float).reshape(n, 6), -1.0, 1.0)
        alive = np.ones(n, dtype=bool)
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        total = np.zeros(n)
        final_raw = np.zeros((n, OBS_DIM))
        final_base = np.zeros((n, 6))
        none = np.zeros(n, dtype=bool)
        base_action = self._base_action
        for k in range(cfg.hold):
            if k > 0:
                base_action = self._base_predict(none)
            raw, r, term, trunc, info = self.venv.step(combine_actions(base_action, res, self._authority))
            self._raw = np.asarray(raw, dtype=float)
            inner = r
            if cfg.effort_weight > 0:
                inner = inner - cfg.effort_weight * np.sum(info["tau_applied"] ** 2, axis=1)
            if cfg.l1_weight > 0:
                inner = inner - cfg.l1_weight * _l1_error(info["eta"], info["eta_d"])
            total += np.where(alive, inner, 0.0)
            self._stats.add(alive, info["eta"], info["eta_d"], info["tau_applied"], info["saturated"])
            ended = alive & (term | trunc)
            if ended.any():
                terminated |= ended & term
                truncated |= ended & trunc & ~term
                final_raw[ended] = self._raw[ended]
                final_base[ended] = base_action[ended]
                alive &= ~ended
                if not alive.any():
                    break
        done = ~alive
        infos: list[dict[str, Any]] = [{} for _ in range(n)]
        if done.any():
            idx = np.flatnonzero(done)
            final_obs = self._features(final_raw[idx], final_base[idx], res[idx])
            for j, i in enumerate(idx):
                infos[i] = {"terminal_observation": final_obs[j], "TimeLimit.truncated": bool(truncated[i]),
                            "episode_metrics": self._stats.pop(i), "episode_seed": self._episode_seeds[i]}
            seeds: list[int | None] | None = None
            if self._seed_list.seeds is not None:
                seeds = [0] * n
                for i in idx:
                    seeds[i] = self._episode_seeds[i] = self._seed_list.next()
            raw, _ = self.venv.reset(seed=seeds, options={"reset_mask": done})
            self._raw = np.asarray(raw, dtype=float)
        self._base_action = self._base_predict(done)
        self._prev = np.where(done[:, None], 0.0, res)
        obs = self._features(self._raw, self._base_action, self._prev)
        return obs, (cfg.reward_scale * total).astype(np.float32), done, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        if attr_name in ("render_mode",):
            return [None for _ in self._get_indices(indices)]
        target = self if attr_name in ("config", "base") else self.venv
        return [getattr(target, attr_name) for _ in self._get_indices(indices)]
