"""``M4 + residual``: a base controller plus a trained residual, as one drop-in policy on raw observations.

:class:`ResidualPolicy` answers SB3's ``predict(observation, state=None, episode_start=None,
deterministic=True) -> (action, state)`` on raw ``ROVTrack-v0`` observations ``(31,)`` / ``(n, 31)`` at the
control rate, through the same :class:`~agents.residual_features.ResidualStepper` as the training
environments (:mod:`train.residual_env`):

* every call, the base controller (M4) gives ``a_base`` (its adaptive state advanced by one period, reset
  where ``episode_start`` is true);
* every ``hold``-th call of an episode (the first included), the residual actor sees
  :func:`~agents.residual_features.residual_features` (observation, ``a_base``, previous residual) and gives ``r``;
* the action is ``clip(a_base + authority * r, -1, 1)``.

With a zero residual (a freshly zero-initialised actor, or :meth:`ResidualPolicy.zero`) the actions are the
base controller's, bit for bit. Episode starts come from ``episode_start`` when given; without it, an
observation whose time ``t`` is below ``dt / 2`` (and the very first call) starts an episode.

Loading (:meth:`ResidualPolicy.load`):

* an exported actor (``<stem>.json`` + ``<stem>.npz``, written by :mod:`train.export`; what
  ``agents/pretrained/`` ships): evaluated in NumPy, no torch needed;
* a training output directory (``config.json`` + ``model.zip``, or ``best/best_model.zip`` with
  ``which="best"``) or an SB3 ``.zip`` beside such a ``config.json``: evaluated with SB3 (needs the ``rl`` extra;
  ``stable_baselines3`` is imported lazily, never :mod:`train`). A file of an unfinished run (no
  ``COMPLETE.json``: killed or interrupted, :mod:`agents.training_run`) loads with a ``RuntimeWarning`` naming the
  command that resumes the run; its missing final model is a ``ValueError`` with the same command.

This module needs NumPy only for an exported actor: it imports neither torch, Stable-Baselines3 nor :mod:`train`.

:data:`PRETRAINED` is the shipped policy; :func:`load_pretrained` loads it.
"""

from __future__ import annotations

import functools
import json
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from agents._actor_kernel import affine_rows
from agents.base import Controller, episode_start_mask, observation_batch
from agents.classical import make_controller
from agents.residual_features import ResidualConfig, ResidualStepper, ZeroPolicy
from agents.training_run import unfinished_run_state
from rov_gym.spaces import OBS_SLICES

PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
#: The shipped residual policy (exported actor + metadata).
PRETRAINED = PRETRAINED_DIR / "m4_residual.json"
#: The format tag of an exported actor's metadata (``<stem>.json``, written by :mod:`train.export`).
ACTOR_FORMAT = "rovtrack-residual-actor"


@functools.cache
def shipped_policies(directory: Path = PRETRAINED_DIR) -> dict[str, Path]:
    """The shipped learned policies by name: every exported actor in ``agents/pretrained/`` under the ``name`` of
    its metadata (the residual on M4 and the policies trained from scratch on ``field``). ``<name>:seed=<k>``
    names training seed ``k``'s actor (``agents/pretrained/seeds/``), for statistics across training seeds.

    Raises:
        RuntimeError: two shipped files claim one name.
    """
    found: dict[str, Path] = {}
    for path in sorted(Path(directory).glob("*.json")):
        meta = json.loads(path.read_text())
        if str(meta.get("format", "")).split("/")[0] != ACTOR_FORMAT:
            continue
        name = str(meta.get("name") or path.stem)
        if name in found:
            raise RuntimeError(f"shipped policies {found[name].name} and {path.name} are both named {name!r}")
        found[name] = path
    return found


#: :func:`shipped_policies` (read once).
SHIPPED = shipped_policies()


def shipped_path(name: str, seed: int | None = None) -> Path:
    """The exported actor of a shipped learned policy (:data:`SHIPPED`), or of one of its training seeds."""
    if name not in SHIPPED:
        raise ValueError(f"unknown shipped policy {name!r}; valid: {sorted(SHIPPED)}")
    path = SHIPPED[name]
    if seed is not None:
        path = PRETRAINED_DIR / "seeds" / f"{path.stem}_seed{int(seed)}.json"
    if not path.exists():
        raise FileNotFoundError(f"{name}{'' if seed is None else f' seed {seed}'}: {path} is not shipped")
    return path


_ACTIVATIONS = {
    "relu": lambda x: np.maximum(x, np.float32(0.0)),
    "tanh": np.tanh,
    "elu": lambda x: np.where(x > 0, x, np.expm1(np.minimum(x, np.float32(0.0)))),
}


class NumpyActor:
    """A deterministic MLP actor: hidden layers with ``activation`` (``relu``, ``tanh``, ``elu``), then ``tanh`` or
    ``clip``; ``layers``: ``[(W, b), ...]`` with ``y = x W^T + b``.

    It computes in float32, the precision SB3 trains the actor in (its torch forward pass casts the features to
    float32 too). The matrix products are a compiled loop (:mod:`agents._actor_kernel`) that gives each row the
    same bits whatever the batch it is in, which a BLAS product does not. The action is returned as float64.
    """

    def __init__(self, layers: list[tuple[np.ndarray, np.ndarray]], activation: str = "relu", output: str = "tanh"):
        if activation not in _ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(_ACTIVATIONS)}, got {activation!r}")
        if output not in ("tanh", "clip"):
            raise ValueError(f"output must be 'tanh' or 'clip', got {output!r}")
        self.layers = [(np.asarray(w, dtype=np.float32), np.asarray(b, dtype=np.float32)) for w, b in layers]
        for k, (w, b) in enumerate(self.layers):
            if w.ndim != 2 or b.shape != (w.shape[0],):
                raise ValueError(f"layer {k}: W must be (out, in) and b (out,), got {w.shape} and {b.shape}")
        self._transposed = [np.ascontiguousarray(w.T) for w, _ in self.layers]
        self.activation = activation
        self.output = output

    @classmethod
    def zeros(cls, in_dim: int, hidden: tuple[int, ...] = (), out_dim: int = 6) -> NumpyActor:
        sizes = [in_dim, *hidden, out_dim]
        return cls([(np.zeros((o, i)), np.zeros(o)) for i, o in zip(sizes[:-1], sizes[1:], strict=True)])

    def __call__(self, features: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(features, dtype=np.float32)
        if x.ndim != 2 or x.shape[1] != self.layers[0][0].shape[1]:
            raise ValueError(f"features must have shape (n, {self.layers[0][0].shape[1]}), got {x.shape}")
        act = _ACTIVATIONS[self.activation]
        last = len(self.layers) - 1
        for k, ((_, b), w_t) in enumerate(zip(self.layers, self._transposed, strict=True)):
            x = affine_rows(x, w_t, b)
            if k < last:
                x = act(x)
        out = np.tanh(x) if self.output == "tanh" else np.clip(x, np.float32(-1.0), np.float32(1.0))
        return out.astype(np.float64)


class SB3Actor:
    """The deterministic action of an SB3 model (``model.predict(features, deterministic=True)``)."""

    def __init__(self, model: Any) -> None:
        self.model = model

    def __call__(self, features: np.ndarray) -> np.ndarray:
        action, _ = self.model.predict(np.asarray(features, dtype=np.float32), deterministic=True)
        return np.asarray(action, dtype=np.float64)


class ResidualPolicy:
    """Base controller + trained residual with SB3's ``predict`` (see the module docstring).

    Args:
        base: The base controller (``predict`` on raw observations, per-env state reset by ``episode_start``).
        actor: Callable ``features (n, 39) -> residual (n, 6)`` in ``[-1, 1]``.
        config: The :class:`~agents.residual_features.ResidualConfig` the actor was trained with.
        dt: Control period (s) used to detect episode starts from the observation's time (default: ``base.dt``).
        name: A label (``"M4+residual"``).
    """

    def __init__(self, base: Any, actor: Any, config: ResidualConfig | dict | None = None, *, dt: float | None = None,
                 name: str = "M4+residual") -> None:
        self.actor = actor
        self.stepper = ResidualStepper(base, config)
        self.config = self.stepper.config
        self.dt = float(dt if dt is not None else getattr(base, "dt", 0.0))
        self.name = name
        self.metadata: dict[str, Any] = {}

    @property
    def base(self) -> Any:
        """The base controller."""
        return self.stepper.base

    def predefined_time(self) -> float | None:
        """The base controller's predefined time (``None`` for a policy trained from scratch)."""
        return self.base.predefined_time() if isinstance(self.base, Controller) else None

    def predefined_time_source(self) -> str:
        """The base controller's :meth:`~agents.base.Controller.predefined_time_source`."""
        return self.base.predefined_time_source() if isinstance(self.base, Controller) else "scenario"

    def __repr__(self) -> str:
        return (f"ResidualPolicy({self.name}, base={self.base!r}, authority={self.config.authority}, "
                f"hold={self.config.hold})")

    # ------------------------------------------------------------------ construction
    @classmethod
    def zero(cls, env: Any, config: ResidualConfig | dict | None = None, base: str = "M4",
             **base_kwargs: Any) -> ResidualPolicy:
        """``base`` with an all-zero residual (reproduces the base controller exactly)."""
        cfg = config if isinstance(config, ResidualConfig) else ResidualConfig.from_dict(config)
        actor = NumpyActor.zeros(cfg.feature_dim, out_dim=cfg.action_dim)
        return cls(make_controller(base, env, **base_kwargs), actor, cfg,
                   dt=_env_dt(env), name=f"{base}+zero-residual")

    @classmethod
    def load(cls, path: str | Path | None = None, env: Any = None, *, which: str = "final",
             base_kwargs: dict[str, Any] | None = None) -> ResidualPolicy:
        """Load a residual policy and build its base controller for ``env`` (see the module docstring).

        Args:
            path: Exported ``.json`` (or its ``.npz``), a training output directory, or an SB3 ``.zip``;
                default the shipped :data:`PRETRAINED`.
            env: The environment to run on (configures M4: vehicle, dt, tc, action_scale).
            which: For a training directory: ``"final"`` (``model.zip``) or ``"best"`` (``best/best_model.zip``).
            base_kwargs: Extra base-controller arguments (override the saved ones).
        """
        p = Path(PRETRAINED if path is None else path)
        if p.suffix == ".npz":
            p = p.with_suffix(".json")
        if p.is_dir() and not (p / "config.json").exists():
            cands = sorted(p.glob("*.json"))
            if len(cands) == 1:
                p = cands[0]
        _check_finished(p)
        if p.suffix == ".json" and p.name != "config.json":
            meta = json.loads(p.read_text())
            if meta.get("format", "").split("/")[0] != ACTOR_FORMAT:
                raise ValueError(f"{p} is not an exported residual actor (format {meta.get('format')!r})")
            w = np.load(p.parent / meta.get("weights", p.with_suffix(".npz").name))
            n_layers = len([k for k in w.files if k.startswith("W")])
            actor: Any = NumpyActor([(w[f"W{i}"], w[f"b{i}"]) for i in range(n_layers)], meta["activation"],
                                    meta["output"])
        else:
            run_dir = p if p.is_dir() else p.parent
            if p.name == "config.json":
                run_dir = p.parent
            cfg_path = run_dir / "config.json"
            if not cfg_path.exists() and (run_dir.parent / "config.json").exists():  # best/best_model.zip
                cfg_path = run_dir.parent / "config.json"
            if not cfg_path.exists():
                raise FileNotFoundError(f"no config.json beside {p}: cannot tell the residual configuration")
            meta = json.loads(cfg_path.read_text())
            if p.suffix == ".zip":
                zip_path = p
            else:
                zip_path = cfg_path.parent / ("best/best_model.zip" if which == "best" else "model.zip")
            if not zip_path.is_file():
                state = unfinished_run_state(cfg_path.parent)
                raise ValueError(f"{zip_path} not found" + (f": {state.message()}" if state is not None else ""))
            import stable_baselines3  # a raw training run needs SB3 (the rl extra); exported actors do not

            model = getattr(stable_baselines3, meta["algo"].upper()).load(zip_path, device="cpu")
            actor = SB3Actor(model)
        kwargs = {**meta.get("base_kwargs", {}), **(base_kwargs or {})}
        base_name = meta.get("base", "M4")
        if base_name == ZeroPolicy.name:  # trained from scratch: the actor is the whole policy
            base: Any = ZeroPolicy()
            name = meta.get("name") or meta.get("algo", "learned").upper()
        else:
            base = make_controller(base_name, env, **kwargs)
            name = meta.get("name") or f"{base_name}+residual"
        policy = cls(base, actor, meta["residual"], dt=_env_dt(env), name=name)
        policy.metadata = meta
        trained_dt = meta.get("dt")
        if trained_dt is not None and env is not None and not math.isclose(float(trained_dt), policy.dt, rel_tol=1e-9):
            warnings.warn(f"residual policy trained at dt={trained_dt} s runs at dt={policy.dt} s: the residual is "
                          f"held {policy.config.hold} control steps, i.e. a different time", RuntimeWarning,
                          stacklevel=2)
        return policy

    @classmethod
    def from_env(cls, env: Any, path: str | Path | None = None, which: str = "final", **base_kwargs: Any
                 ) -> ResidualPolicy:
        """``load(path, env)`` (default the shipped policy): the ``"module:Class"`` hook of ``evaluate``, e.g.
        ``"agents.residual:ResidualPolicy"`` or ``"agents.residual:ResidualPolicy:path=runs/sac/policy_best.json"``."""
        return cls.load(path, env, which=which, base_kwargs=base_kwargs or None)

    def get_params(self) -> dict[str, Any]:
        """What identifies this policy (for result tables): base, residual configuration, provenance."""
        base_cfg = self.base.config() if callable(getattr(self.base, "config", None)) else {}
        keep = ("algo", "steps", "seed", "wall_time_s", "training_command", "which", "steps_of_best", "scenario")
        return {"name": self.name, "base": getattr(self.base, "name", type(self.base).__name__),
                "base_config": base_cfg, "residual": self.config.as_dict(),
                **{k: self.metadata[k] for k in keep if k in self.metadata}}

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget all per-environment state (the next call starts new episodes)."""
        self.stepper.reset()

    # ------------------------------------------------------------------ control
    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """Normalised actions ``float32`` ``(6,)`` / ``(n, 6)`` (see the module docstring); ``state`` passes through."""
        obs = observation_batch(observation)  # checked before any state changes
        single = np.ndim(observation) == 1
        start = episode_start_mask(episode_start, obs.shape[0])
        if start is None:  # an episode starts at t = 0 (the stepper also starts every episode on its first call)
            start = obs[:, OBS_SLICES["t"].start] < 0.5 * self.dt if self.dt > 0 else np.zeros(obs.shape[0], dtype=bool)
        due = self.stepper.observe(obs, start)
        if due.any():
            idx = np.flatnonzero(due)
            # float32 as SB3 hands actions to the environment during training
            raw = np.asarray(self.actor(self.stepper.features(idx))).astype(np.float32).reshape(len(idx), -1)
            self.stepper.hold(raw, idx)
        action = self.stepper.act()
        return (action[0] if single else action), state

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        return self.predict(observation)[0]


def _env_dt(env: Any) -> float | None:
    if env is None:
        return None
    base = getattr(env, "unwrapped", env)
    for cand in (base, env):
        dt = getattr(cand, "dt", None)
        if dt is not None:
            return float(dt)
    if hasattr(env, "get_attr"):
        return float(env.get_attr("dt")[0])
    return None


def _check_finished(path: Path) -> None:
    """Warn when ``path`` belongs to an unfinished training run (its files are those of the last checkpoint or
    evaluation, not of the requested steps); the message names the command that resumes it."""
    state = unfinished_run_state(path)
    if state is not None:
        warnings.warn(f"evaluating a file of an unfinished run: {state.message()}", RuntimeWarning, stacklevel=3)


def load_pretrained(env: Any, **kwargs: Any) -> ResidualPolicy:
    """The shipped ``M4 + residual`` policy (:data:`PRETRAINED`) for ``env``."""
    return ResidualPolicy.load(PRETRAINED, env, **kwargs)
