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
  ``stable_baselines3`` is imported lazily, never :mod:`train`).

This module needs NumPy only for an exported actor: it imports neither torch, Stable-Baselines3 nor :mod:`train`.

:data:`PRETRAINED` is the shipped policy; :func:`load_pretrained` loads it.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from agents.base import episode_start_mask, observation_batch
from agents.residual_features import ResidualConfig, ResidualStepper, ZeroPolicy

PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
#: The shipped residual policy (exported actor + metadata).
PRETRAINED = PRETRAINED_DIR / "m4_residual.json"
#: The shipped learned policies by name (exported actors, NumPy only): ``M4+RL`` (on the paper's M4, unchanged: a
#: wrench residual plus M4's own parameters modulated online, :mod:`agents.residual_features`), the wrench residual
#: on M4 without adaptation on x, y, z, and the policies trained from scratch on ``ROVTrack-v0`` (``field``).
#: ``<name>:seed=<k>`` names training seed ``k``'s actor (``agents/pretrained/seeds/``), for statistics across
#: training seeds.
SHIPPED = {"M4+RL": PRETRAINED_DIR / "m4_rl.json", "M4+residual": PRETRAINED, "PPO": PRETRAINED_DIR / "ppo.json",
           "SAC": PRETRAINED_DIR / "sac.json"}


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
    "relu": lambda x: np.maximum(x, 0.0),
    "tanh": np.tanh,
    "elu": lambda x: np.where(x > 0, x, np.expm1(np.minimum(x, 0.0))),
}


class NumpyActor:
    """A deterministic MLP actor in NumPy: hidden layers with ``activation``, then ``tanh`` or ``clip``."""

    def __init__(self, layers: list[tuple[np.ndarray, np.ndarray]], activation: str = "relu", output: str = "tanh"):
        if activation not in _ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(_ACTIVATIONS)}, got {activation!r}")
        if output not in ("tanh", "clip"):
            raise ValueError(f"output must be 'tanh' or 'clip', got {output!r}")
        self.layers = [(np.asarray(w, dtype=np.float64), np.asarray(b, dtype=np.float64)) for w, b in layers]
        self.activation = activation
        self.output = output

    @classmethod
    def zeros(cls, in_dim: int, hidden: tuple[int, ...] = (), out_dim: int = 6) -> NumpyActor:
        sizes = [in_dim, *hidden, out_dim]
        return cls([(np.zeros((o, i)), np.zeros(o)) for i, o in zip(sizes[:-1], sizes[1:], strict=True)])

    def __call__(self, features: np.ndarray) -> np.ndarray:
        x = np.asarray(features, dtype=np.float64)
        act = _ACTIVATIONS[self.activation]
        for k, (w, b) in enumerate(self.layers):
            x = x @ w.T + b
            if k < len(self.layers) - 1:
                x = act(x)
        return np.tanh(x) if self.output == "tanh" else np.clip(x, -1.0, 1.0)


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

    def __repr__(self) -> str:
        return (f"ResidualPolicy({self.name}, base={self.base!r}, authority={self.config.authority}, "
                f"hold={self.config.hold})")

    # ------------------------------------------------------------------ construction
    @classmethod
    def zero(cls, env: Any, config: ResidualConfig | dict | None = None, base: str = "M4",
             **base_kwargs: Any) -> ResidualPolicy:
        """``base`` with an all-zero residual (reproduces the base controller exactly)."""
        from agents import make_policy

        cfg = config if isinstance(config, ResidualConfig) else ResidualConfig.from_dict(config)
        actor = NumpyActor.zeros(cfg.feature_dim, out_dim=cfg.action_dim)
        return cls(make_policy(base, env, **base_kwargs), actor, cfg,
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
        from agents import make_policy

        p = Path(PRETRAINED if path is None else path)
        if p.suffix == ".npz":
            p = p.with_suffix(".json")
        if p.is_dir() and not (p / "config.json").exists():
            cands = sorted(p.glob("*.json"))
            if len(cands) == 1:
                p = cands[0]
        if p.suffix == ".json" and p.name != "config.json":
            meta = json.loads(p.read_text())
            if meta.get("format", "").split("/")[0] != "rovtrack-residual-actor":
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
            import stable_baselines3  # a raw training run needs SB3 (the rl extra); exported actors do not

            model = getattr(stable_baselines3, meta["algo"].upper()).load(zip_path, device="cpu")
            actor = SB3Actor(model)
        kwargs = {**meta.get("base_kwargs", {}), **(base_kwargs or {})}
        base_name = meta.get("base", "M4")
        if base_name == ZeroPolicy.name:  # trained from scratch: the actor is the whole policy
            base: Any = ZeroPolicy()
            name = meta.get("name") or meta.get("algo", "learned").upper()
        else:
            base = make_policy(base_name, env, **kwargs)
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
            start = obs[:, 30] < 0.5 * self.dt if self.dt > 0 else np.zeros(obs.shape[0], dtype=bool)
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


def load_pretrained(env: Any, **kwargs: Any) -> ResidualPolicy:
    """The shipped ``M4 + residual`` policy (:data:`PRETRAINED`) for ``env``."""
    return ResidualPolicy.load(PRETRAINED, env, **kwargs)
