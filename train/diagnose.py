"""How a saved SB3 checkpoint acts on its run's validation episodes: action statistics and the attitude error's
spectrum, to tell a limit cycle (error power at a few Hz) from a slow or steady error.

    python -m train.diagnose RUN_DIR/best/best_model.zip [--episodes 8] [--noise-off] [--mask-previous]

The run's ``config.json`` (in the checkpoint's folder or its parent) gives the learner, residual configuration,
reward, base controller and scenario; the episodes are the scenario's first ``--episodes`` validation seeds, the
policy is deterministic. Over ``t >= --after`` seconds (default the scenario's Tc) it prints, per DOF of the
learner's wrench action: the mean ``|a|``, the mean ``|a_t - a_{t-1}|`` per RL step and the fraction of RL steps at
which ``a`` changes sign; the episode metrics of the training callback (position and attitude RMSE at t >= Tc,
requested effort, saturated fraction, ``residual_flip_rate``); and per attitude axis the true error's RMS, mean,
dominant frequency and share of its power (mean removed per episode) above 1 Hz. ``--noise-off`` runs the
episodes without sensor noise; ``--mask-previous`` zeroes the previous-action features (``prev_res_*``) before the
policy sees them.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.residual_features import FEATURE_NAMES
from evaluate.cli_common import integer_type, real_type
from evaluate.metrics.tracking import tracking_error
from rov_gym.scenarios import Randomization
from rov_gym.spaces import OBS_SLICES

NOISE_OFF = {f.name: 0.0 for f in dataclasses.fields(Randomization) if f.name.startswith("noise_")}
#: The held residual's place in the learner's features.
PREVIOUS_ACTION = [i for i, name in enumerate(FEATURE_NAMES) if name.startswith("prev_res_")]


def run_config(checkpoint: Path) -> dict[str, Any]:
    """The ``config.json`` of the run that saved ``checkpoint`` (its folder or the folder above)."""
    for folder in (checkpoint.parent, checkpoint.parent.parent):
        if (folder / "config.json").is_file():
            return json.loads((folder / "config.json").read_text())
    raise SystemExit(f"train.diagnose: error: no config.json next to {checkpoint} or one folder up")


def rollout(checkpoint: Path, episodes: int, noise_off: bool = False, mask_previous: bool = False,
            duration: float | None = None) -> dict[str, Any]:
    """Run the checkpoint deterministically on the first ``episodes`` validation seeds of its run's scenario.

    Returns ``actions`` ``(T, episodes, action_dim)`` per RL step, ``attitude_error`` ``(T, episodes, 3)`` (true,
    wrapped, after each RL step), ``rl_dt`` (s), ``metrics`` (the episodes' ``episode_metrics``) and ``config``.
    """
    from rov_gym.scenarios import get_scenario
    from train.algos import ALGORITHMS
    from train.envs import make_eval_env
    from train.residual_env import ResidualConfig, RewardShaping

    cfg = run_config(checkpoint)
    if cfg.get("vecnormalize"):
        raise SystemExit("train.diagnose: error: runs with VecNormalize are not supported")
    residual = ResidualConfig.from_dict(cfg["residual"])
    env = make_eval_env(episodes, residual, reward=RewardShaping.from_dict(cfg.get("reward")),
                        scenario=cfg["scenario"], conditions=cfg.get("conditions"), base=cfg.get("base", "M4"),
                        base_kwargs=cfg.get("base_kwargs", {}),
                        duration=duration, randomization=NOISE_OFF if noise_off else None)
    batch = env.venv.batch
    model = ALGORITHMS[cfg["algo"]].load(str(checkpoint), device="cpu")
    eta, eta_d = OBS_SLICES["eta"], OBS_SLICES["eta_d"]
    obs, actions, errors, metrics = env.reset(), [], [], {}
    while True:
        seen = obs.copy()
        if mask_previous:
            seen[:, PREVIOUS_ACTION] = 0.0
        action, _ = model.predict(seen, deterministic=True)
        actions.append(np.asarray(action, dtype=float).copy())
        obs, _, done, infos = env.step(action)
        errors.append(tracking_error(batch.raw[:, eta], batch.raw[:, eta_d])[:, 3:])
        metrics.update({i: info["episode_metrics"] for i, info in enumerate(infos) if "episode_metrics" in info})
        if done.all():
            break
    return {"actions": np.array(actions)[:-1], "attitude_error": np.array(errors)[:-1], "metrics": metrics,
            "rl_dt": float(batch.venv.dt) * residual.hold, "config": cfg, "tc": float(get_scenario(cfg["scenario"]).tc)}


def action_statistics(actions: np.ndarray) -> dict[str, np.ndarray]:
    """Per DOF over ``(T, n, d)`` actions: mean ``|a|``, mean ``|Δa|`` per step and the sign-change fraction."""
    return {"mean_abs": np.abs(actions).mean(axis=(0, 1)),
            "mean_abs_change": np.abs(np.diff(actions, axis=0)).mean(axis=(0, 1)),
            "sign_changes": (actions[1:] * actions[:-1] < 0).mean(axis=(0, 1))}


def spectrum_statistics(error: np.ndarray, dt: float, split_hz: float = 1.0) -> dict[str, np.ndarray]:
    """Per axis of ``(T, n, 3)`` errors sampled every ``dt``: RMS, mean, the dominant frequency (Hz) and the share
    of the power (each episode's mean removed) above ``split_hz``."""
    x = error - error.mean(axis=0)
    power = (np.abs(np.fft.rfft(x, axis=0)) ** 2).mean(axis=1)[1:]  # (F, 3) without the mean
    freq = np.fft.rfftfreq(x.shape[0], dt)[1:]
    total = power.sum(axis=0)
    # A constant error has no fluctuation: its share is 0, not the ratio of two rounding residues.
    flat = (x ** 2).sum(axis=(0, 1)) <= 1e-20 * np.maximum((error ** 2).sum(axis=(0, 1)), np.finfo(float).tiny)
    share = np.where(flat, 0.0, power[freq > split_hz].sum(axis=0) / np.where(flat, 1.0, total))
    return {"rms": np.sqrt((error ** 2).mean(axis=(0, 1))), "mean": error.mean(axis=(0, 1)),
            "dominant_hz": freq[np.argmax(power, axis=0)], "share_above": share}


def report(result: dict[str, Any], after: float) -> str:
    """The printed diagnosis of :func:`rollout`'s ``result`` over ``t >= after``."""
    start = int(round(after / result["rl_dt"]))
    if result["actions"].shape[0] - start < 4:
        raise SystemExit(f"train.diagnose: error: fewer than 4 RL steps at t >= {after:g} s; lower --after")
    acts = action_statistics(result["actions"][start:])
    spec = spectrum_statistics(result["attitude_error"][start:], result["rl_dt"])
    keys = ("pos_rmse_tc", "att_rmse_tc", "effort_request", "saturated_fraction", "residual_flip_rate")
    ms = list(result["metrics"].values())
    fmt = lambda v: np.array2string(np.asarray(v), precision=3, suppress_small=True)  # noqa: E731
    lines = [f"{result['config']['algo']} on {result['config']['scenario']}, {len(ms)} validation episodes, "
             f"t >= {after:g} s, RL step {result['rl_dt']:g} s",
             f"action mean |a|        {fmt(acts['mean_abs'])}",
             f"action mean |da|       {fmt(acts['mean_abs_change'])}",
             f"action sign changes    {fmt(acts['sign_changes'])}",
             "episode metrics        " + ", ".join(f"{k} {np.mean([m[k] for m in ms]):.4g}" for k in keys if ms
                                                     and k in ms[0]),
             f"attitude error rms     {fmt(spec['rms'])} rad (roll, pitch, yaw)",
             f"attitude error mean    {fmt(spec['mean'])} rad",
             f"dominant frequency     {fmt(spec['dominant_hz'])} Hz",
             f"power share above 1 Hz {fmt(spec['share_above'])}"]
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m train.diagnose", description=__doc__.split("\n\n")[0])
    p.add_argument("checkpoint", type=Path, help="an SB3 .zip saved by python -m train (best/ or checkpoints/)")
    p.add_argument("--episodes", type=integer_type(1), default=8, help="first N validation seeds (default 8)")
    p.add_argument("--after", type=real_type(0.0), default=None, help="window start in s (default the Tc)")
    p.add_argument("--duration", type=real_type(0.0, strict_minimum=True), default=None,
                   help="episode length in s (default the scenario's)")
    p.add_argument("--noise-off", action="store_true", help="no sensor noise")
    p.add_argument("--mask-previous", action="store_true", help="zero the previous-action features")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not args.checkpoint.is_file():
        parser.error(f"checkpoint {str(args.checkpoint)!r} not found")
    result = rollout(args.checkpoint, args.episodes, args.noise_off, args.mask_previous, args.duration)
    print(report(result, result["tc"] if args.after is None else args.after))
    return 0


if __name__ == "__main__":
    sys.exit(main())
