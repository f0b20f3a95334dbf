"""Export a trained SB3 actor to a small, torch-free file pair that :class:`agents.residual.ResidualPolicy` loads.

``<stem>.npz`` holds the deterministic actor's layers ``W0, b0, W1, b1, ...`` (float32, ``y = x W^T + b``);
``<stem>.json`` holds the format tag, the hidden activation, the output map (``"tanh"`` for SAC/TQC/TD3,
``"clip"`` for PPO's Gaussian mean), the residual configuration, the base controller and whatever
provenance the caller adds (training command, seed, steps, wall time, measured figures).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import PPO, TD3
from stable_baselines3.common.base_class import BaseAlgorithm

from train.algos import SQUASHED_GAUSSIAN, algorithm_name
from train.rundir import atomic_write, write_text

FORMAT = "rovtrack-residual-actor/1"

_ACT_NAMES = {th.nn.ReLU: "relu", th.nn.Tanh: "tanh", th.nn.ELU: "elu"}


def _linear_layers(modules: list[th.nn.Module]) -> tuple[list[th.nn.Linear], str | None]:
    linears = [m for m in modules if isinstance(m, th.nn.Linear)]
    acts = {_ACT_NAMES[type(m)] for m in modules if type(m) in _ACT_NAMES}
    if len(acts) > 1:
        raise ValueError(f"mixed activations {acts} are not supported")
    return linears, (acts.pop() if acts else None)


def actor_layers(model: BaseAlgorithm) -> tuple[list[tuple[np.ndarray, np.ndarray]], str, str]:
    """``([(W, b), ...], hidden_activation, output)`` of the deterministic actor of a SAC, TQC, TD3 or PPO model."""
    policy = model.policy
    if isinstance(model, SQUASHED_GAUSSIAN):
        hidden, act = _linear_layers(list(policy.actor.latent_pi))
        mu = policy.actor.mu
        mu = mu[0] if isinstance(mu, th.nn.Sequential) else mu
        layers, output = [*hidden, mu], "tanh"
    elif isinstance(model, TD3):
        mods = list(policy.actor.mu)
        layers, act = _linear_layers(mods[:-1] if isinstance(mods[-1], th.nn.Tanh) else mods)
        output = "tanh"
    elif isinstance(model, PPO):
        hidden, act = _linear_layers(list(policy.mlp_extractor.policy_net))
        layers, output = [*hidden, policy.action_net], "clip"
    else:
        raise TypeError(f"unsupported model {type(model).__name__}")
    if act is None:
        act = "relu"
    return [(lin.weight.detach().cpu().numpy().astype(np.float32), lin.bias.detach().cpu().numpy().astype(np.float32))
            for lin in layers], act, output


def export_actor(model: BaseAlgorithm, path: str | Path, residual_config: dict[str, Any], *,
                 base: str = "M4", base_kwargs: dict[str, Any] | None = None,
                 metadata: dict[str, Any] | None = None) -> Path:
    """Write ``<path>.npz`` and ``<path>.json`` (``path`` without suffix, or ending in .json/.npz).

    Returns the JSON path."""
    path = Path(path)
    stem = path.with_suffix("") if path.suffix in (".json", ".npz") else path
    layers, act, output = actor_layers(model)
    arrays = {}
    for i, (w, b) in enumerate(layers):
        arrays[f"W{i}"], arrays[f"b{i}"] = w, b
    npz = stem.with_suffix(".npz")
    atomic_write(npz, lambda tmp: np.savez_compressed(tmp, **arrays))
    meta = {
        "format": FORMAT,
        "weights": npz.name,
        "algo": algorithm_name(model),
        "activation": act,
        "output": output,
        "layer_sizes": [int(layers[0][0].shape[1])] + [int(w.shape[0]) for w, _ in layers],
        "base": base,
        "base_kwargs": base_kwargs or {},
        "residual": residual_config,
        "num_timesteps": int(model.num_timesteps),
        **(metadata or {}),
    }
    js = stem.with_suffix(".json")
    write_text(js, json.dumps(meta, indent=2, default=_json_default) + "\n")
    return js


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    return str(o)
