"""The policy protocol shared by every agent, and what the model-based controllers have in common.

Every agent answers Stable-Baselines3's call
``predict(observation, state=None, episode_start=None, deterministic=True) -> (action, state)``
(``stable_baselines3.common.type_aliases.PolicyPredictor``), so that
``stable_baselines3.common.evaluation.evaluate_policy`` and our own evaluation score the
classical controllers and learned policies with the same calls.

* ``observation``: one ``(31,)`` observation or a batch ``(n_envs, 31)`` (layout in
  :mod:`rov_gym.spaces`).
* ``action``: ``float32`` in ``[-1, 1]``, shape ``(6,)`` or ``(n_envs, 6)``; the requested wrench is
  ``clip(action, -1, 1) * action_scale`` (as ``ROVTrack-v0`` applies it). A wrench beyond the
  actuator's reach is clipped here, per DOF.
* ``state``: returned unchanged (``None``): the controllers are stateful only through what they
  integrate (M4's fuzzy weights), which they keep per environment and reset where
  ``episode_start`` is true.

Each ``predict`` (or :meth:`Controller.compute_wrench`) call is one control period: M4 advances its
adaptation by ``dt`` per call.

Backends: ``backend="numba"`` (default) computes ``predict`` / ``compute_wrench`` in one compiled call
(:mod:`agents._kernels`); ``backend="numpy"`` runs the readable NumPy reference, one function per
equation (:meth:`Controller.control_terms`, always NumPy). The two agree to rounding (tested).
"""

from __future__ import annotations

import inspect
import warnings
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, Protocol, Self, runtime_checkable

import numpy as np

from agents import _kernels
from agents.nominal import NominalModel
from rov_gym import validation
from rov_gym.kernel_dispatch import SerialOrThreaded
from rov_gym.kinematics import kinematic_terms, ssa
from rov_gym.params import VehicleParams, as_vehicle
from rov_gym.spaces import OBS_DIM, OBS_SLICES, split_observation

#: Switching functions offered for the discontinuous term of the sliding-mode controllers.
SWITCHING_FUNCTIONS = ("sign", "boundary_layer")

#: Largest |observation entry| a controller accepts. Measured: M1-M4 give finite actions (and M4 finite weights)
#: on random observations up to 1e50 and overflow from 1e100 (M3) and 1e200 (all); 1e9 m, m/s, rad or s is far
#: beyond anything physical, far inside what the arithmetic handles.
MAX_ABS_OBSERVATION = 1e9

#: Environment attributes a controller reads in :meth:`Controller.from_env`.
ENV_ATTRIBUTES = ("vehicle", "dt", "tc", "action_scale")

#: Implementations of ``predict`` / ``compute_wrench``: compiled (default) or the NumPy reference.
BACKENDS = ("numba", "numpy")
_NO_MASK = np.zeros(0, dtype=bool)
_NO_SCALE = np.zeros(0)
_NO_WEIGHTS = np.zeros((0, 1, 6))
_NO_ACTION = np.zeros((0, 6), dtype=np.float32)
_NO_MODULATION = np.zeros((0, len(_kernels.MODULATION_NAMES), 6))


def pack_law(law: int, gains: list[np.ndarray], *, scalars: list[float] | None = None,
             centres: np.ndarray | None = None, rules: int = _kernels.RULES_JOINT,
             switching: str = "sign") -> tuple[int, np.ndarray, np.ndarray, np.ndarray, int, int]:
    """A control law's arguments for :mod:`agents._kernels` (gain rows in the order of ``GAIN_ROWS[law]``)."""
    assert len(gains) == len(_kernels.GAIN_ROWS[law])
    return (law, np.stack(gains), np.array(scalars if scalars is not None else [0.0]),
            np.array(centres if centres is not None else [0.0]), rules,
            _kernels.SWITCH_SIGN if switching == "sign" else _kernels.SWITCH_BOUNDARY)


def episode_start_mask(episode_start: np.ndarray | None, n: int) -> np.ndarray | None:
    """SB3's ``episode_start`` as a bool ``(n,)`` mask (``None`` stays ``None``), one entry per observation."""
    if episode_start is None:
        return None
    mask = np.asarray(episode_start, dtype=bool).reshape(-1)
    if mask.shape != (n,):
        raise ValueError(f"episode_start must have {n} entries (one per observation), got shape "
                         f"{np.shape(episode_start)}")
    return mask


def observation_batch(observation: Any) -> np.ndarray:
    """A ``(31,)`` or ``(n, 31)`` observation as a float64 ``(n, 31)`` array, checked (the one check of every agent).

    A controller given a non-finite measurement would return NaN actions and, for M4, integrate NaN
    into its fuzzy weights for the rest of the episode; so a non-finite value, or one beyond
    :data:`MAX_ABS_OBSERVATION` (where the control laws' powers overflow), is refused here, before
    anything is computed or any state changes. ``ROVTrack-v0`` never emits a non-finite one (a diverging
    step ends the episode with the last finite state).

    Raises:
        TypeError: for values that are not real numbers (strings, complex, dicts).
        ValueError: for a wrong shape, or a NaN/inf entry or one beyond ``MAX_ABS_OBSERVATION``, naming the
            observation slice(s) (``eta``, ``nu``, ...) and the environment rows holding it.
    """
    if isinstance(observation, Mapping):
        raise TypeError("dict observations are not supported: ROVTrack-v0 observations are flat (31,) arrays")
    obs = validation.real_array(observation, "observation")
    if obs.ndim == 1:
        obs = obs[None]
    if obs.ndim != 2 or obs.shape[1] != OBS_DIM or obs.shape[0] == 0:
        raise ValueError(f"observation must have shape ({OBS_DIM},) or (n_envs, {OBS_DIM}) with n_envs >= 1, got "
                         f"{np.shape(observation)}")
    # One pass for both checks: the max of |obs| is NaN if any entry is (and NaN <= x is false).
    if not np.abs(obs).max() <= MAX_ABS_OBSERVATION:
        finite = np.isfinite(obs)
        bad = ~finite if not finite.all() else np.abs(obs) > MAX_ABS_OBSERVATION
        what = "non-finite values (NaN or inf)" if not finite.all() else \
            f"values beyond +-{MAX_ABS_OBSERVATION:g} (the range the control laws evaluate without overflow)"
        parts = [f"{name} [{sl.start}:{sl.stop}]" for name, sl in OBS_SLICES.items() if bad[:, sl].any()]
        rows = np.flatnonzero(bad.any(axis=1))
        raise ValueError(f"observation holds {what} in {', '.join(parts)} of environment row(s) "
                         f"{rows[:10].tolist()}{' ...' if rows.size > 10 else ''}: refused before the controller "
                         "acts (its state is left unchanged)")
    return obs


def sig(x: np.ndarray, power: float | np.ndarray) -> np.ndarray:
    """``sig(x)^a = |x|^a sign(x)``, elementwise."""
    return np.abs(x) ** power * np.sign(x)


def switching_function(s: np.ndarray, kind: str = "sign", width: float | np.ndarray = 0.01) -> np.ndarray:
    """The discontinuous term: ``sign(s)``, or ``sat(s / width)`` inside a boundary layer of ``width``."""
    if kind == "sign":
        return np.sign(s)
    if kind == "boundary_layer":
        return np.clip(s / width, -1.0, 1.0)
    raise ValueError(f"switching must be one of {SWITCHING_FUNCTIONS}, got {kind!r}")


def check_switching(kind: str, width: float | np.ndarray) -> tuple[str, np.ndarray]:
    """Validate a switching choice: ``kind`` in :data:`SWITCHING_FUNCTIONS`, ``boundary_width > 0`` (per DOF)."""
    if kind not in SWITCHING_FUNCTIONS:
        raise ValueError(f"switching must be one of {SWITCHING_FUNCTIONS}, got {kind!r}")
    return kind, as_gain(width, "boundary_width")


def as_gain(value: float | np.ndarray, name: str, *, minimum: float = 0.0, strict: bool = True,
            maximum: float | None = None, strict_maximum: bool = True) -> np.ndarray:
    """A scalar or per-DOF gain as a read-only ``(6,)`` array, checked against its allowed range.

    Raises:
        TypeError: naming ``name`` for a value that is not a real number (a string, a complex number).
        ValueError: naming ``name`` and the allowed range when a value is outside it, not finite, or not
            1 or 6 values.
    """
    arr = validation.finite_vector(value, name, 6, broadcast_scalar=True)
    low_ok = arr > minimum if strict else arr >= minimum
    high_ok = np.ones(6, dtype=bool) if maximum is None else (arr < maximum if strict_maximum else arr <= maximum)
    if not (np.all(low_ok) and np.all(high_ok)):
        lo = f"{name} > {minimum:g}" if strict else f"{name} >= {minimum:g}"
        hi = "" if maximum is None else (f" and < {maximum:g}" if strict_maximum else f" and <= {maximum:g}")
        raise ValueError(f"{name} must satisfy {lo}{hi}, got {value!r}")
    arr.setflags(write=False)
    return arr


def _read_env_attribute(env: Any, name: str) -> Any:
    """``name`` from a Gymnasium env (through wrappers), a native vector env, or an SB3 ``VecEnv``."""
    base = getattr(env, "unwrapped", env)
    for candidate in (base, env):
        try:
            return getattr(candidate, name)
        except AttributeError:
            pass
    if hasattr(env, "get_attr"):  # SB3 VecEnv (DummyVecEnv, SubprocVecEnv, VecNormalize...), gymnasium vector envs
        values = env.get_attr(name)
        if len(values) == 0:
            raise ValueError(f"environment {type(env).__name__} returned no value for attribute {name!r}")
        return values[0]
    if hasattr(env, "get_wrapper_attr"):
        return env.get_wrapper_attr(name)
    raise AttributeError(name)


def env_parameters(env: Any) -> dict[str, Any]:
    """What a controller needs from an environment: ``vehicle``, ``dt``, ``tc``, ``action_scale``.

    Read from ``getattr(env, "unwrapped", env)`` (a ``ROVTrack-v0`` env, wrapped or not, or the
    native vector env) and, for a Stable-Baselines3 ``VecEnv``, from ``env.get_attr(name)[0]``.

    Raises:
        ValueError: naming the attribute the environment does not expose.
    """
    out: dict[str, Any] = {}
    for name in ENV_ATTRIBUTES:
        try:
            out[name] = _read_env_attribute(env, name)
        except AttributeError as exc:
            raise ValueError(
                f"environment {type(env).__name__} has no attribute {name!r}; controllers read "
                f"{list(ENV_ATTRIBUTES)} from a ROVTrack-v0 environment (or pass them to the constructor)"
            ) from exc
    return out


@runtime_checkable
class PredefinedTimePolicy(Protocol):
    """A policy that may state the time by which it converges (:class:`Controller`, the residual policy)."""

    def predefined_time(self) -> float | None:
        """The predefined time (s), or ``None``: the scenario's ``Tc`` applies."""

    def predefined_time_source(self) -> str:
        """Where the predefined time comes from (``"policy M4 (tcs=5, tcr=5)"``)."""


class Controller(ABC):
    """Base class of the model-based controllers: nominal model, tracking errors, ``predict``.

    Args:
        vehicle: Vehicle parameters (or a bundled name) of the nominal model; default ``"bluerov2"``.
        dt: Control period (s): the step of any integration inside the controller (M4's weights).
        tc: The predefined time ``Tc`` (s) of the predefined-time controllers (M3, M4); M1 and M2
            keep it only for reference.
        action_scale: Wrench per unit action ``(6,)`` (N, N·m), as the environment's
            ``action_scale``; needed by :meth:`predict`, not by :meth:`compute_wrench`.
        include_restoring: Nominal model with ``g(eta)`` (a variant beyond the paper; default off).
        backend: ``"numba"`` (default, compiled) or ``"numpy"`` (the readable reference), see :data:`BACKENDS`.

    Use :meth:`from_env` to take ``vehicle``, ``dt``, ``tc`` and ``action_scale`` from an environment.
    """

    #: Short name (``"M1"`` ... ``"M4"``).
    name: str = "controller"

    def __init__(self, vehicle: VehicleParams | str | None = None, *, dt: float = 1e-3, tc: float = 5.0,
                 action_scale: np.ndarray | None = None, include_restoring: bool = False,
                 backend: str = "numba", **unknown: Any) -> None:
        if unknown:
            raise ValueError(f"unknown {type(self).__name__} ({self.name}) parameter(s) {sorted(unknown)}; valid "
                             f"parameters: {self.parameter_names()}")
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self.backend = backend
        self.vehicle = as_vehicle(vehicle)
        self.nominal = NominalModel(self.vehicle, include_restoring=include_restoring)
        self.dt = validation.real_number(dt, "dt", minimum=0.0, strict_minimum=True)
        self.tc = validation.real_number(tc, "tc", minimum=0.0, strict_minimum=True)
        self.action_scale = None if action_scale is None else as_gain(action_scale, "action_scale")
        self._packed_law: tuple | None = None
        self._kernel = SerialOrThreaded(_kernels.control_serial, _kernels.control_parallel)

    @property
    def action_scale(self) -> np.ndarray | None:
        """Wrench per unit action ``(6,)`` (N, N·m), read-only; ``None`` if not given."""
        return self._action_scale

    @action_scale.setter
    def action_scale(self, value: np.ndarray | None) -> None:
        self._action_scale = None if value is None else as_gain(value, "action_scale")
        self._scale_k = None if value is None else np.array(self._action_scale)  # writable: one kernel type

    # ------------------------------------------------------------------ construction
    @classmethod
    def parameter_names(cls) -> list[str]:
        """The constructor's parameter names, from every class of the hierarchy (for error messages)."""
        names: set[str] = set()
        for klass in cls.__mro__:
            init = klass.__dict__.get("__init__")
            if init is not None and klass is not object:
                names.update(p.name for p in inspect.signature(init).parameters.values()
                             if p.name != "self" and p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL))
        return sorted(names)

    @classmethod
    def from_env(cls, env: Any, **params: Any) -> Self:
        """A controller configured from an environment (see :func:`env_parameters`); ``params`` override."""
        return cls(**{**env_parameters(env), **params})

    def config(self) -> dict[str, Any]:
        """The constructor arguments that reproduce this controller (JSON-friendly)."""
        out: dict[str, Any] = {"vehicle": self.vehicle.name, "dt": self.dt, "tc": self.tc,
                               "include_restoring": self.nominal.include_restoring}
        if self.action_scale is not None:
            out["action_scale"] = self.action_scale.tolist()
        return out

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name}, vehicle={self.vehicle.name!r}, dt={self.dt:g}, tc={self.tc:g})"

    # ------------------------------------------------------------------ predefined time
    def predefined_time(self) -> float | None:
        """The time (s) by which the design makes every DOF converge, or ``None`` when it names none (M1, M2):
        the scenario's ``Tc`` applies then. M3: ``tc``; M4: ``max(tcs, tcr)``."""
        return None

    def predefined_time_source(self) -> str:
        """Where :meth:`predefined_time` comes from, for the results (``"policy M3 (tc=5)"``)."""
        return f"policy {self.name} (tc={self.tc:g})"

    def settling_time_bound(self) -> float | None:
        """Upper bound (s) on the settling time of every DOF the design guarantees (``None``: no bound)."""
        return None

    def sliding_phase_bound(self) -> float | None:
        """Upper bound (s) on the sliding phase (``None``: the design states none)."""
        return None

    def reaching_phase_bound(self) -> float | None:
        """Upper bound (s) on the reaching phase (``None``: the design states none)."""
        return None

    def time_bounds(self) -> dict[str, float]:
        """The stated bounds among :meth:`settling_time_bound`, :meth:`sliding_phase_bound` and
        :meth:`reaching_phase_bound`, by method name (recorded with the results)."""
        bounds = {"settling_time_bound": self.settling_time_bound(), "sliding_phase_bound": self.sliding_phase_bound(),
                  "reaching_phase_bound": self.reaching_phase_bound()}
        return {k: float(v) for k, v in bounds.items() if v is not None}

    # ------------------------------------------------------------------ errors
    #: The batch :meth:`predict` has checked, while it runs (the inner calls need not check it again).
    _checked_batch: np.ndarray | None = None

    def as_batch(self, observation: np.ndarray) -> np.ndarray:
        """A ``(31,)`` or ``(n, 31)`` observation as a float64 ``(n, 31)`` array, checked (see observation_batch)."""
        if observation is self._checked_batch:
            return observation
        return observation_batch(observation)

    def tracking_errors(self, observation: np.ndarray) -> dict[str, np.ndarray]:
        """Parts of a batch of observations and the errors every controller uses.

        ``e1 = eta - eta_d`` (angles as smallest signed angles, :func:`rov_gym.kinematics.ssa`),
        ``e1_dot = J(eta) nu - eta_d_dot``, and ``jdot_nu = J_dot(eta, nu) nu`` (analytic). All ``(n, 6)``.
        """
        parts = split_observation(self.as_batch(observation))
        eta, nu = parts["eta"], parts["nu"]
        e1 = eta - parts["eta_d"]
        e1[:, 3:] = ssa(e1[:, 3:])
        parts["e1"] = e1
        eta_rate, parts["jdot_nu"] = kinematic_terms(eta, nu)
        parts["e1_dot"] = eta_rate - parts["eta_d_dot"]
        return parts

    # ------------------------------------------------------------------ control
    def compute_wrench(self, observation: np.ndarray) -> np.ndarray:
        """Requested body wrench ``tau`` ``(n, 6)`` (N, N·m) for observations ``(31,)`` or ``(n, 31)``.

        One call is one control period. A memoryless law (M1-M3) is the compiled kernel's, or
        :meth:`control_terms`' ``tau`` with ``backend="numpy"``; M4 also advances its adaptation by ``dt``.
        """
        if self.backend == "numba":
            return self._compiled(self.as_batch(observation))[0]
        return self.control_terms(observation)["tau"]

    def control_terms(self, observation: np.ndarray) -> dict[str, np.ndarray]:
        """The intermediate quantities of the control law (``s``, ``tau``, ...), without changing any state."""
        raise NotImplementedError

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Reset the integrated state of the environments where ``mask`` is true (all if ``None``).

        The base controllers integrate nothing: nothing to reset.
        """
        return None

    def _prepare_batch(self, n_envs: int) -> None:
        """Hook: make room for ``n_envs`` environments (M4 allocates its weights); nothing in the base."""
        return None

    @abstractmethod
    def _law_arguments(self) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, int, int]:
        """The law for :mod:`agents._kernels`: ``(law, gains (G, 6), scalars, centres, rules, switching)``."""

    def _weights_for_kernel(self) -> np.ndarray:
        """The adaptive weights the kernel reads and updates in place (none in the base controllers)."""
        return _NO_WEIGHTS

    def _modulation_for_kernel(self) -> np.ndarray:
        """Per-environment parameter multipliers the kernel reads (none: only M4 has them, :mod:`agents.m4`)."""
        return _NO_MODULATION

    def _compiled(self, obs: np.ndarray, mask: np.ndarray | None = None, *,
                  with_action: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """``(tau, action)`` of a batch in one compiled call (``action`` ``None`` unless ``with_action``).

        Packs the gains once, at the first call (the controllers' gains are fixed at construction).
        """
        if self._packed_law is None:
            self._packed_law = self._law_arguments()
        law, gains, scalars, centres, rules, switching = self._packed_law
        n = obs.shape[0]
        if with_action:
            scale = self._scale_k
            if scale is None:
                self._missing_action_scale()
            action = np.empty((n, 6), dtype=np.float32)
        else:
            scale, action = _NO_SCALE, _NO_ACTION
        tau = np.empty((n, 6))
        ok = self._kernel(n, law, np.ascontiguousarray(obs), _NO_MASK if mask is None else mask,
                          self._weights_for_kernel(), self.nominal.packed, self.nominal.mass_matrix, gains, scalars,
                          centres, rules, switching, tau, action, scale, self._modulation_for_kernel())
        if not ok:
            # raises the reference's KinematicSingularityError
            kinematic_terms(obs[:, OBS_SLICES["eta"]], obs[:, OBS_SLICES["nu"]])
        return tau, (action if with_action else None)

    def _missing_action_scale(self) -> None:
        raise ValueError(f"{type(self).__name__} has no action_scale: build it with from_env(env) or pass "
                         "action_scale=env.action_scale to map wrenches to normalised actions")

    def wrench_to_action(self, tau: np.ndarray) -> np.ndarray:
        """``clip(tau / action_scale, -1, 1)`` as ``float32``."""
        if self.action_scale is None:
            self._missing_action_scale()
        return np.clip(np.asarray(tau, dtype=float) / self.action_scale, -1.0, 1.0).astype(np.float32)

    def predict(self, observation: np.ndarray | Mapping[str, np.ndarray], state: Any = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """SB3's policy call: normalised actions for one or a batch of observations.

        Args:
            observation: ``(31,)`` or ``(n_envs, 31)``.
            state: Passed through unchanged (no recurrent state).
            episode_start: ``(n_envs,)`` booleans; the integrated state of the flagged environments
                is reset before the action is computed.
            deterministic: Ignored (the controllers are deterministic).

        Returns:
            ``(action, state)``: ``float32`` actions in ``[-1, 1]``, shape ``(6,)`` or ``(n_envs, 6)``.
        """
        del deterministic
        obs = observation_batch(observation)
        single = np.ndim(observation) == 1
        n = obs.shape[0]
        mask = episode_start_mask(episode_start, n)
        self._prepare_batch(n)
        if self.backend == "numba":  # the episode-start reset is part of the compiled call
            action = self._compiled(obs, mask, with_action=True)[1]
            return (action[0] if single else action), state
        if mask is not None and mask.any():
            self.reset(mask)
        self._checked_batch = obs
        try:
            action = self.wrench_to_action(self.compute_wrench(obs))
        finally:
            self._checked_batch = None
        return (action[0] if single else action), state

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """``predict(observation)[0]``."""
        return self.predict(observation)[0]


def warn_reallocation(name: str, old: int, new: int) -> None:
    """Warn that adaptive state was discarded because the batch size changed."""
    warnings.warn(f"{name}: batch size changed from {old} to {new} environments; the adaptive state was "
                  "re-initialised for the new batch", RuntimeWarning, stacklevel=3)
