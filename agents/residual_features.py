"""What a shipped residual policy needs at inference: its configuration, its features, the action
combination and the hold rule (:class:`ResidualStepper`), in NumPy only.

The base controller (M4 in this project; any object with SB3's ``predict(observation, state=None,
episode_start=None, deterministic=True) -> (action, state)`` on raw ``(31,)`` / ``(n, 31)`` observations)
runs at the simulator's control rate (``dt``). A residual ``r in [-1, 1]^6`` is held for ``hold`` control
steps and added to the base command::

    a_k = clip(a_base(obs_k) + authority * r, -1, 1)        (normalised wrench, per DOF)

so ``authority`` is the residual's reach as a fraction of the actuator's wrench range (``action_scale``)
per DOF (Silver et al. 2018, *Residual Policy Learning*). With ``r = 0`` the actions are the base
controller's, bit for bit. :class:`ResidualStepper` is the one implementation of that rule: the training
environments (:mod:`train.residual_env`) and :class:`agents.residual.ResidualPolicy` both step through it.

Learner observation (:func:`residual_features`, ``float32``, :data:`FEATURE_DIM` = 39 values)
--------------------------------------------------------------------------------------------
====== ======================================================== ==========================================
slice  feature                                                  map
====== ======================================================== ==========================================
0:27   body-frame errors, feed-forward and gravity direction    :func:`rov_gym.features.tracking_features`
       (the table of :mod:`rov_gym.features`)                   with the config's symlog scales
27:33  the base controller's command (normalised, in [-1, 1])   as is
33:39  the previous residual ``r`` (in [-1, 1])                 as is
====== ======================================================== ==========================================

The symlog maps keep errors from a millimetre to metres (the ``field`` scenario starts about 3 m off)
O(1); every feature is finally clipped to ``[-obs_clip, obs_clip]``. The scales are fixed (in
:class:`ResidualConfig`) rather than running statistics, so a saved policy needs nothing else.
Features are built from the (noisy) measured observation the base controller sees, and the base
command in them is the one the next control step applies.

Online modulation of M4 (``ResidualConfig.modulation``; the ``M4+RL`` action mode)
---------------------------------------------------------------------------------
With ``modulation`` naming some of :data:`MODULATED_PARAMETERS`, the learner's action also holds 6 values per
named parameter (after the wrench residual of the DOFs with authority > 0), mapped per DOF to the multipliers of
:meth:`agents.m4.PredefinedTimeFuzzySMC.set_modulation` (:func:`modulation_multipliers`): ``gamma``
``gamma_scale = 1 + a`` (in ``[0, 2]``), ``leakage`` ``leakage_max * max(a, 0)``, ``surface`` and ``reaching``
``gain_range ** a``. ``a = 0`` is the identity, so the zero action is M4 bit for bit. A modulation chosen at a
control step takes effect from the next one (that step's base command is in the learner's features) and holds
for ``hold`` steps. The held modulation actions are appended to the features, and with ``error_integral`` the time
integral (since the episode start) of the measured position and attitude errors, in the NED frame and Euler
angles, rotated into the body frame as the errors above (symlog, ``integral_scale``): the memory a slowly
wandering current needs.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from agents.base import episode_start_mask
from rov_gym import validation
from rov_gym.features import (
    TRACKING_FEATURE_DIM,
    TRACKING_SCALES,
    euler_rate_to_body,
    rotate_in,
    symlog,
    tracking_features,
)
from rov_gym.kinematics import rotation_matrix, ssa
from rov_gym.spaces import OBS_DIM

FEATURE_DIM = 39
#: Feature names, in order (see the module docstring).
FEATURE_NAMES = tuple(
    [f"e_p_b_{c}" for c in "xyz"] + [f"e_att_b_{c}" for c in "pqr"] + [f"e_v_b_{c}" for c in "uvw"]
    + [f"e_w_b_{c}" for c in "pqr"] + [f"v_d_b_{c}" for c in "uvw"] + [f"w_d_b_{c}" for c in "pqr"]
    + [f"a_d_b_{c}" for c in "xyz"] + [f"alpha_d_b_{c}" for c in "pqr"] + [f"g_b_{c}" for c in "xyz"]
    + [f"base_{c}" for c in ("X", "Y", "Z", "K", "M", "N")] + [f"prev_res_{c}" for c in ("X", "Y", "Z", "K", "M", "N")]
)



#: Names of the optional base-controller state features (``ResidualConfig.base_state``), appended after
#: :data:`FEATURE_NAMES` (:func:`base_state_features`): how M4's normalised command would change without its adaptive
#: fuzzy term, that term as a normalised body wrench, and M4's sliding surface ``s`` per DOF.
BASE_STATE_NAMES = tuple([f"no_fuzzy_delta_{c}" for c in ("X", "Y", "Z", "K", "M", "N")]
                         + [f"fuzzy_{c}" for c in ("X", "Y", "Z", "K", "M", "N")]
                         + [f"surface_{c}" for c in ("x", "y", "z", "phi", "theta", "psi")])


#: The M4 parameters a learner can modulate online (``ResidualConfig.modulation``), in action order.
MODULATED_PARAMETERS = ("gamma", "leakage", "surface", "reaching")
_DOF_NAMES = ("X", "Y", "Z", "K", "M", "N")
#: Names of the error-integral features (``ResidualConfig.error_integral``).
INTEGRAL_NAMES = tuple([f"int_e_p_b_{c}" for c in "xyz"] + [f"int_e_att_b_{c}" for c in "pqr"])


@dataclass(frozen=True)
class ResidualConfig:
    """How the residual is applied and observed (saved with every trained policy; needed at inference).

    Attributes:
        authority: Residual reach per DOF as a fraction of the actuator's wrench range
            (``env.action_scale``): a scalar or 6 values in ``[0, 2]``, at least one > 0 (0 gives a DOF none).
        hold: Control steps per RL step (the residual is held over them), >= 1.
        base_state: Append the base controller's state (:data:`BASE_STATE_NAMES`, M4's fuzzy term and
            surface) to the features.
        modulation: The M4 parameters the learner modulates online (a subset of :data:`MODULATED_PARAMETERS`;
            module docstring); ``()`` (default): a wrench residual only. With modulation, ``authority`` may be 0.
        leakage_max, gain_range: The modulation maps (leakage ``leakage_max * max(a, 0)`` > 0; gain scale
            ``gain_range ** a``, ``gain_range > 1``).
        error_integral: Append the error integrals (:data:`INTEGRAL_NAMES`) to the features.
        integral_scale: Symlog scale of the error integrals (m s, rad s).
        pos_scale, att_scale, lin_vel_scale, ang_vel_scale, surface_scale: Scales ``s`` of the symlog features;
            likewise ``ref_lin_vel_scale``, ``ref_ang_vel_scale``, ``ref_lin_acc_scale``, ``ref_ang_acc_scale``.
        obs_clip: Features are clipped to ``[-obs_clip, obs_clip]``.
        residual_gate: Position error (m) above which the wrench residual fades out (0: never): its authority is
            scaled by ``clip(2 - |e_p| / residual_gate, 0, 1)`` at every control step, full up to the gate and none
            beyond twice it. The residual is a tracking correction: in the saturated approach M4 alone drives the
            vehicle (an ungated residual slows the approach: docs/learned.md).
        gate_attitude: With ``residual_gate``, whether the gate fades the attitude residual (K, M, N) too;
            ``False``: X, Y, Z only, so that the residual holds the attitude during the approach as well.
    """

    authority: float | tuple[float, ...] = 0.3
    hold: int = 5
    base_state: bool = False
    pos_scale: float = 0.05
    att_scale: float = 0.02
    lin_vel_scale: float = 0.05
    ang_vel_scale: float = 0.05
    ref_lin_vel_scale: float = 0.1
    ref_ang_vel_scale: float = 0.1
    ref_lin_acc_scale: float = 0.01
    ref_ang_acc_scale: float = 0.01
    surface_scale: float = 0.05
    obs_clip: float = 10.0
    modulation: tuple[str, ...] = ()
    leakage_max: float = 2.0
    gain_range: float = 4.0
    error_integral: bool = False
    integral_scale: float = 0.05
    residual_gate: float = 0.0
    gate_attitude: bool = True

    def __post_init__(self) -> None:
        mod = (self.modulation,) if isinstance(self.modulation, str) else tuple(self.modulation)
        unknown = [m for m in mod if m not in MODULATED_PARAMETERS]
        if unknown or len(set(mod)) != len(mod):
            raise ValueError(f"modulation must be distinct names of {MODULATED_PARAMETERS}, got {self.modulation!r}")
        object.__setattr__(self, "modulation", tuple(m for m in MODULATED_PARAMETERS if m in mod))
        object.__setattr__(self, "error_integral", bool(self.error_integral))
        auth = np.broadcast_to(np.asarray(self.authority, dtype=float), (6,))
        if not (np.all(np.isfinite(auth)) and np.all(auth >= 0) and np.all(auth <= 2)
                and (np.any(auth > 0) or self.modulation)):
            raise ValueError(f"authority must be in [0, 2] (scalar or 6 values, at least one > 0 unless the action "
                             f"modulates M4), got {self.authority!r}")
        if not float(self.gain_range) > 1.0:
            raise ValueError(f"gain_range must be > 1, got {self.gain_range!r}")
        if isinstance(self.authority, (list, tuple, np.ndarray)):
            object.__setattr__(self, "authority", tuple(float(a) for a in auth))
        if int(self.hold) != self.hold or self.hold < 1:
            raise ValueError(f"hold must be an integer >= 1, got {self.hold!r}")
        object.__setattr__(self, "hold", int(self.hold))
        object.__setattr__(self, "base_state", bool(self.base_state))
        object.__setattr__(self, "gate_attitude", bool(self.gate_attitude))
        for f in dataclasses.fields(self):
            if f.name in ("authority", "hold", "base_state", "modulation", "error_integral", "gate_attitude"):
                continue
            v = float(getattr(self, f.name))
            if f.name == "residual_gate":
                if not np.isfinite(v) or v < 0:
                    raise ValueError(f"residual_gate must be finite and >= 0 (m; 0: no gate), got {v!r}")
            elif not np.isfinite(v) or v <= 0:
                raise ValueError(f"{f.name} must be finite and > 0, got {v!r}")

    @property
    def authority_vector(self) -> np.ndarray:
        """``authority`` as a ``(6,)`` float array."""
        return np.broadcast_to(np.asarray(self.authority, dtype=float), (6,)).copy()

    @property
    def active_dofs(self) -> np.ndarray:
        """The DOFs with authority > 0: the learner's action has one entry per active DOF."""
        return np.flatnonzero(self.authority_vector > 0)

    @property
    def residual_dim(self) -> int:
        """The wrench residual's share of the action (the number of :attr:`active_dofs`)."""
        return int(self.active_dofs.size)

    @property
    def action_dim(self) -> int:
        """The learner's action size: the :attr:`active_dofs`, then 6 per modulated parameter."""
        return self.residual_dim + 6 * len(self.modulation)

    def split(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A learner's action ``(n, action_dim)`` as the 6-DOF wrench residual ``(n, 6)`` and the modulation
        actions ``(n, 6 * len(modulation))``."""
        a = np.asarray(action, dtype=float)
        a = a.reshape(-1, a.shape[-1]) if a.ndim else a.reshape(1, 1)
        if not self.modulation:
            return self.expand(a), np.zeros((a.shape[0], 0))
        if a.shape[-1] != self.action_dim:
            raise ValueError(f"action must have {self.action_dim} entries per environment (residual on DOFs "
                             f"{self.active_dofs.tolist()}, then 6 per modulated parameter {self.modulation}), "
                             f"got shape {np.shape(action)}")
        residual = np.zeros((a.shape[0], 6))
        residual[:, self.active_dofs] = a[:, :self.residual_dim]
        return residual, a[:, self.residual_dim:]

    def expand(self, residual: np.ndarray) -> np.ndarray:
        """A learner's action ``(n, action_dim)`` (or ``(n, 6)``) as the 6-DOF residual ``(n, 6)``, 0 where inactive."""
        r = np.asarray(residual, dtype=float)
        r = r.reshape(-1, r.shape[-1]) if r.ndim else r.reshape(1, 1)
        if r.shape[-1] == 6:
            return r
        if r.shape[-1] != self.residual_dim:
            raise ValueError(f"residual must have {self.residual_dim} (active DOFs {self.active_dofs.tolist()}) or 6 "
                             f"entries per environment, got shape {np.shape(residual)}")
        out = np.zeros((r.shape[0], 6))
        out[:, self.active_dofs] = r
        return out

    @property
    def feature_names(self) -> tuple[str, ...]:
        """The names of the features this configuration produces, in order."""
        held = tuple(f"mod_{p}_{c}" for p in self.modulation for c in _DOF_NAMES)
        return (FEATURE_NAMES + (BASE_STATE_NAMES if self.base_state else ()) + held
                + (INTEGRAL_NAMES if self.error_integral else ()))

    @property
    def feature_dim(self) -> int:
        """The number of features this configuration produces."""
        return len(self.feature_names)

    def as_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        if isinstance(d["authority"], tuple):
            d["authority"] = list(d["authority"])
        d["modulation"] = list(d["modulation"])
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> ResidualConfig:
        d = dict(d or {})
        for key in ("authority", "modulation"):
            if isinstance(d.get(key), list):
                d[key] = tuple(d[key])
        return validation.dataclass_from(cls, d, "ResidualConfig")


# ---------------------------------------------------------------------------------------------- features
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
    out = np.empty((n, FEATURE_DIM))
    scales = {k: getattr(cfg, k) for k in TRACKING_SCALES}  # ResidualConfig has checked them (finite, > 0)
    out[:, :TRACKING_FEATURE_DIM] = tracking_features(obs, scales)
    out[:, 27:33] = base
    out[:, 33:39] = prev
    np.clip(out, -cfg.obs_clip, cfg.obs_clip, out=out)
    out = out.astype(np.float32)
    return out[0] if single else out


def base_state_features(base: Any, observation: np.ndarray, weights: np.ndarray,
                        config: ResidualConfig | None = None, modulation: np.ndarray | None = None) -> np.ndarray:
    """:data:`BASE_STATE_NAMES` of an M4-like base controller (``control_terms(observation, weights)``,
    ``nominal``, ``action_scale``) for ``(n, 31)`` observations and its fuzzy weights ``(n, k, 6)`` of this
    control step (before the step's update): ``float64`` ``(n, 18)``.

    With ``tau`` M4's (unclipped) wrench and ``f = -diag(M_o) J^-1 (What^T Psi)`` the part of it its fuzzy term
    commands: ``clip((tau - f) / action_scale, -1, 1) - clip(tau / action_scale, -1, 1)`` (what the command would
    change by without the adaptive term, so a per-DOF multiple of it as residual removes the term where the
    residual has authority), ``f / action_scale``, and the surface ``s`` symlog-scaled by ``surface_scale``.
    ``modulation`` ``(n, 4, 6)``: M4's online multipliers of these rows (default: none).
    """
    cfg = config or ResidualConfig()
    if not (callable(getattr(base, "control_terms", None)) and hasattr(base, "nominal")
            and getattr(base, "action_scale", None) is not None):
        raise TypeError(f"base_state features need an M4-like base controller (control_terms with weights, nominal, "
                        f"action_scale); got {type(base).__name__}")
    obs = np.atleast_2d(np.asarray(observation, dtype=float))
    terms = base.control_terms(obs, weights) if modulation is None else base.control_terms(obs, weights, modulation)
    estimate, eta = terms["fuzzy_estimate"], terms["eta"]
    R = rotation_matrix(eta[:, 3], eta[:, 4], eta[:, 5])
    body = np.concatenate([rotate_in(R, estimate[:, :3]), euler_rate_to_body(eta[:, 3], eta[:, 4], estimate[:, 3:])],
                          axis=1)
    scale = np.asarray(base.action_scale, dtype=float)
    fuzzy = -body * np.asarray(base.nominal.mass_diagonal) / scale
    command = np.asarray(terms["tau"], dtype=float) / scale
    out = np.empty((obs.shape[0], 18))
    out[:, :6] = np.clip(command - fuzzy, -1.0, 1.0) - np.clip(command, -1.0, 1.0)
    out[:, 6:12] = fuzzy
    out[:, 12:] = symlog(terms["s"], cfg.surface_scale)
    return out


def modulation_multipliers(actions: np.ndarray, config: ResidualConfig) -> np.ndarray:
    """The modulation actions ``(n, 6 * len(config.modulation))`` in ``[-1, 1]`` as M4's multipliers ``(n, 4, 6)``
    (:meth:`agents.m4.PredefinedTimeFuzzySMC.set_modulation`; the maps of the module docstring; 0 gives the
    identity)."""
    from agents._kernels import MODULATION_IDENTITY, MODULATION_NAMES

    a = np.clip(np.asarray(actions, dtype=float), -1.0, 1.0)
    out = np.empty((a.shape[0], len(MODULATION_NAMES), 6))
    out[:] = np.asarray(MODULATION_IDENTITY)[None, :, None]
    for k, name in enumerate(config.modulation):
        ak = a[:, 6 * k:6 * (k + 1)]
        if name == "gamma":
            out[:, MODULATION_NAMES.index("gamma_scale")] = 1.0 + ak
        elif name == "leakage":
            out[:, MODULATION_NAMES.index("leakage")] = config.leakage_max * np.maximum(ak, 0.0)
        else:
            out[:, MODULATION_NAMES.index(f"{name}_scale")] = config.gain_range ** ak
    return out


def error_integral_features(integral: np.ndarray, observation: np.ndarray, config: ResidualConfig) -> np.ndarray:
    """:data:`INTEGRAL_NAMES` from the NED position / Euler attitude error integrals ``(n, 6)`` at the attitude of
    ``observation`` ``(n, 31)``: rotated into the body frame as the errors of :func:`residual_features`, symlog."""
    eta = np.asarray(observation, dtype=float)[:, 0:6]
    R = rotation_matrix(eta[:, 3], eta[:, 4], eta[:, 5])
    out = np.empty((eta.shape[0], 6))
    out[:, :3] = rotate_in(R, integral[:, :3])
    out[:, 3:] = euler_rate_to_body(eta[:, 3], eta[:, 4], integral[:, 3:])
    return symlog(out, config.integral_scale)


def combine_actions(base_action: np.ndarray, residual: np.ndarray, authority: np.ndarray) -> np.ndarray:
    """``clip(base + authority * clip(residual, -1, 1), -1, 1)``, computed in float64 and returned as ``float32``
    (the dtype of the action space and of the agents' actions): exactly ``base`` for a zero residual.
    ``authority``: ``(6,)``, or ``(n, 6)`` per environment."""
    res = np.clip(np.asarray(residual, dtype=float), -1.0, 1.0)
    return np.clip(np.asarray(base_action, dtype=float) + authority * res, -1.0, 1.0).astype(np.float32)


class ResidualStepper:
    """The hold rule for ``n`` environments: base command every control step, a new residual every ``hold``.

    One control step is :meth:`observe` (the base controller's command for the observation; where an
    episode starts, the base controller's state, the step counter and the held residual restart), then,
    where :meth:`observe` says a residual is due, :meth:`hold` with the residual computed from
    :meth:`features`, then :meth:`act` (the combined action). The training environments hand the learner
    :meth:`features` between RL steps; :class:`agents.residual.ResidualPolicy` calls its actor there.

    Args:
        base: The base controller (``predict`` on raw observations, per-environment state reset by
            ``episode_start``).
        config: The :class:`ResidualConfig`.
    """

    def __init__(self, base: Any, config: ResidualConfig | dict | None = None) -> None:
        self.base = base
        self.config = config if isinstance(config, ResidualConfig) else ResidualConfig.from_dict(config)
        if self.config.modulation and not callable(getattr(base, "set_modulation", None)):
            raise TypeError(f"modulation {self.config.modulation} needs a base controller with set_modulation (M4); "
                            f"got {type(base).__name__}")
        self.authority = self.config.authority_vector
        self.n: int | None = None
        self._allocate(0)

    def _allocate(self, n: int) -> None:
        self.n = n
        self.observation = np.zeros((n, OBS_DIM))
        self.base_action = np.zeros((n, 6))
        self.residual = np.zeros((n, 6))
        self.modulation_action = np.zeros((n, 6 * len(self.config.modulation)))
        self.modulation = modulation_multipliers(self.modulation_action, self.config)
        self.integral = np.zeros((n, 6))
        self.time = np.zeros(n)
        self.counter = np.zeros(n, dtype=np.int64)
        self.base_state = np.zeros((n, len(BASE_STATE_NAMES)))
        self._base_state: Any = None

    def reset(self) -> None:
        """Forget all per-environment state (the next :meth:`observe` starts new episodes everywhere)."""
        self.n = None

    def observe(self, observation: np.ndarray, episode_start: np.ndarray | None) -> np.ndarray:
        """Take one control step's ``(n, 31)`` observation; returns the bool mask of environments due a new
        residual (every ``hold``-th control step of an episode, the first included)."""
        obs = np.asarray(observation, dtype=float).reshape(-1, OBS_DIM)
        n = obs.shape[0]
        start = episode_start_mask(episode_start, n)
        if self.n != n:
            self._allocate(n)
            start = np.ones(n, dtype=bool)
        elif start is None:
            start = np.zeros(n, dtype=bool)
        self.observation = obs
        cfg = self.config
        if start.any():
            self.counter[start] = 0
            self.residual[start] = 0.0
            if cfg.modulation:
                self.modulation_action[start] = 0.0
                self.modulation[start] = modulation_multipliers(self.modulation_action[start], cfg)
            self.integral[start] = 0.0
            self.time[start] = obs[start, 30]
        if cfg.error_integral:
            e = obs[:, 0:6] - obs[:, 12:18]
            e[:, 3:] = ssa(e[:, 3:])
            self.integral += (obs[:, 30] - self.time)[:, None] * e
            self.time = obs[:, 30].copy()
        due = self.counter % cfg.hold == 0
        if cfg.modulation:
            self.base.set_modulation(self.modulation)
        if cfg.base_state and due.any():
            # M4's state as this step's command uses it: before predict() updates (or, at a start, resets) it
            weights = getattr(self.base, "weights", None)
            if weights is None or weights.shape[0] != n:
                weights = np.zeros((n, getattr(self.base, "n_rules", 5), 6))
            weights[start] = 0.0
            self.base_state[due] = base_state_features(self.base, obs[due], weights[due], cfg,
                                                       self.modulation[due] if cfg.modulation else None)
        action, self._base_state = self.base.predict(obs, state=self._base_state, episode_start=start,
                                                     deterministic=True)
        self.base_action = np.asarray(action, dtype=float).reshape(n, 6)
        return due

    def features(self, index: np.ndarray | slice = slice(None)) -> np.ndarray:
        """The learner's features of the environments ``index`` (``float32``): :func:`residual_features` of the
        observation, base command and held residual, then with ``base_state`` :func:`base_state_features`."""
        out = residual_features(self.observation[index], self.base_action[index], self.residual[index], self.config)
        return self._with_state_features(out, index)

    def _with_state_features(self, features: np.ndarray, index: np.ndarray | slice) -> np.ndarray:
        """``features`` (``(m, 39)``) with the configured state features of the environments ``index`` appended:
        base state, held modulation actions, error integrals (clipped, ``float32``)."""
        cfg = self.config
        parts = [features]
        if cfg.base_state:
            parts.append(self.base_state[index])
        if cfg.modulation:
            parts.append(self.modulation_action[index])
        if cfg.error_integral:
            parts.append(error_integral_features(self.integral[index], self.observation[index], cfg))
        if len(parts) == 1:
            return features
        extra = np.clip(np.concatenate(parts[1:], axis=-1), -cfg.obs_clip, cfg.obs_clip).astype(np.float32)
        return np.concatenate([features, extra], axis=-1)

    def terminal_features(self, observation: np.ndarray, base_action: np.ndarray, index: np.ndarray) -> np.ndarray:
        """The features of ended episodes ``index`` at their last ``observation`` and last applied base command; the
        state features are those of their last RL step (the base controller is not asked about the end)."""
        out = residual_features(observation, base_action, self.residual[index], self.config)
        return self._with_state_features(out, index)

    def hold(self, residual: np.ndarray, index: np.ndarray | slice = slice(None)) -> None:
        """Hold the learner's action ``residual`` (``(m, action_dim)``, or ``(m, 6)`` for a wrench residual only;
        clipped to ``[-1, 1]``) in the environments ``index`` from this control step on: the wrench residual now,
        the modulation from the next control step (module docstring)."""
        wrench, modulation = self.config.split(residual)
        self.residual[index] = np.clip(wrench, -1.0, 1.0)
        if self.config.modulation:
            self.modulation_action[index] = np.clip(modulation, -1.0, 1.0)
            self.modulation[index] = modulation_multipliers(self.modulation_action[index], self.config)

    def act(self) -> np.ndarray:
        """This control step's ``float32`` ``(n, 6)`` action :func:`combine_actions` (base, held residual, the
        authority gated by the position error with ``residual_gate``)."""
        self.counter += 1
        return combine_actions(self.base_action, self.residual, self.gated_authority())

    def gated_authority(self) -> np.ndarray:
        """The wrench residual's authority at this control step: ``(6,)``, or ``(n, 6)`` with ``residual_gate``
        (``ResidualConfig``)."""
        gate = self.config.residual_gate
        if gate <= 0:
            return self.authority
        error = np.linalg.norm(self.observation[:, 0:3] - self.observation[:, 12:15], axis=1)
        gated = self.authority * np.clip(2.0 - error / gate, 0.0, 1.0)[:, None]
        if not self.config.gate_attitude:
            gated[:, 3:] = self.authority[3:]
        return gated


class ZeroPolicy:
    """The base "controller" of a policy trained from scratch: always the zero action (so the residual, with
    authority 1, is the whole normalised wrench)."""

    name = "none"

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation)
        return np.zeros(obs.shape[:-1] + (6,), dtype=np.float32), state

    def config(self) -> dict[str, Any]:
        return {}
