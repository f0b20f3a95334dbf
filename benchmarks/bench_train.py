"""Training throughput in RL steps/s: env only, env + policy inference, env + training, per algorithm, in one run.

    python benchmarks/bench_train.py [--n-envs 256] [--seconds 20] [--sim-threads 1] [--e2e-steps 1024000]
    python benchmarks/bench_train.py --only tqc-loss [--sim-threads 1]

Every figure is measured in this run, on the ``field`` scenario with M4 inside (one RL step = ``hold`` = 5
control steps of 10 ms). The baseline is the residual env before batching (``ResidualEnv``, one environment,
the N = 1 case of the batched core), and the old training default (16 environments, PPO with n_steps 400,
batch 800, 10 epochs) is measured beside the new default (256 environments, PPO n_steps 100, batch 6400,
5 epochs; SAC with one gradient step of 1024 per 32 transitions). The last row runs the default
``python -m train`` command itself (PPO, validation on 50 validation episodes included) for ``--e2e-steps``.
``--only tqc-loss`` times TQC's critic loss (forward and backward) and a whole TQC update at the default batch,
sb3-contrib's loss against :mod:`train.quantile_loss`'s closed form, the same tensors in the same run.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import tempfile
import time
from typing import Any

import numpy as np


def _rate(step: Any, n_per_call: int, seconds: float, min_calls: int = 3) -> float:
    step()
    calls, t0 = 0, time.perf_counter()
    while calls < min_calls or time.perf_counter() - t0 < seconds:
        step()
        calls += 1
    return calls * n_per_call / (time.perf_counter() - t0)


def env_only_single(seconds: float) -> float:
    from agents import make_policy
    from agents.residual_features import ResidualConfig
    from train.residual_env import ResidualEnv

    env = ResidualEnv(base=lambda e: make_policy("M4", e), config=ResidualConfig(authority=(1.5, 1.5, 1.5, 0, 0, 0),
                                                                                 base_state=True), scenario="field")
    env.reset(seed=0)
    zero = np.zeros(6, dtype=np.float32)

    def step() -> None:
        _, _, term, trunc, _ = env.step(zero)
        if term or trunc:
            env.reset()

    return _rate(step, 1, seconds)


def make_env(n_envs: int, base: str = "M4") -> Any:
    from agents.residual_features import ResidualConfig
    from train.cli import TRAIN_DEFAULTS
    from train.envs import make_train_env
    from train.residual_env import RewardShaping

    d = TRAIN_DEFAULTS["none" if base == "none" else "M4"]
    return make_train_env(n_envs, ResidualConfig(**d["residual"]), reward=RewardShaping(**d["reward"]), base=base)


def env_only(n_envs: int, seconds: float) -> float:
    env = make_env(n_envs)
    env.reset()
    zero = np.zeros((n_envs, 6), dtype=np.float32)
    return _rate(lambda: env.step(zero), n_envs, seconds)


def env_inference(algo: str, n_envs: int, seconds: float) -> float:
    from train.algos import build_model, hyperparameters

    env = make_env(n_envs)
    model = build_model(algo, env, hyperparameters(algo, n_envs=n_envs), seed=0)
    obs = [env.reset()]

    def step() -> None:
        action, _ = model.predict(obs[0], deterministic=False)
        obs[0], *_ = env.step(action)

    return _rate(step, n_envs, seconds)


def env_training(algo: str, n_envs: int, steps: int, overrides: dict[str, Any] | None = None) -> float:
    from train.algos import build_model, hyperparameters

    env = make_env(n_envs)
    model = build_model(algo, env, hyperparameters(algo, overrides, n_envs=n_envs), seed=0)
    warm = n_envs * (overrides or {}).get("n_steps", 100) if algo == "ppo" else max(20_000, 4 * n_envs)
    model.learn(warm)  # SAC: past learning_starts; PPO: one rollout + update
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - t0)


def end_to_end(steps: int, out: str) -> tuple[float, float]:
    from train.__main__ import main

    t0 = time.perf_counter()
    main(["--steps", str(steps), "--out", out, "--no-progress", "--verbose", "0", "--eval-freq", str(steps // 2),
          "--checkpoint-freq", "0"])
    wall = time.perf_counter() - t0
    import json

    done = json.load(open(os.path.join(out, "config.json")))["num_timesteps"]
    return done / wall, wall


def _seconds_per_call(call: Any, seconds: float) -> float:
    return 1.0 / _rate(call, 1, seconds)


def tqc_loss(seconds: float) -> None:
    """TQC's critic loss and update: sb3-contrib's loss (the baseline) against the closed form, in one run."""
    import torch
    from sb3_contrib import TQC
    from sb3_contrib.common.utils import quantile_huber_loss as reference
    from stable_baselines3.common.logger import configure

    from agents.residual_features import ResidualConfig
    from train.algos import build_model, hyperparameters
    from train.envs import make_train_env
    from train.quantile_loss import quantile_huber_loss

    hp = hyperparameters("tqc", {"learning_starts": 0}, n_envs=256)
    n_target = hp["n_critics"] * (hp["n_quantiles"] - hp["top_quantiles_to_drop_per_net"])
    current = torch.randn(hp["batch_size"], hp["n_critics"], hp["n_quantiles"], requires_grad=True)
    target = 3 * torch.randn(hp["batch_size"], 1, n_target)
    times = {}
    for name, loss in (("sb3-contrib", reference), ("closed form", quantile_huber_loss)):
        times[f"loss, {name}"] = _seconds_per_call(
            lambda loss=loss: torch.autograd.grad(loss(current, target, sum_over_quantiles=False), current), seconds)
    env = make_train_env(256, ResidualConfig(), train_duration=1.0, base="none")
    model = build_model("tqc", env, hp, seed=0)
    model.set_logger(configure(None, []))
    model.learn(4 * 256)  # fills the buffer (and trains: learning_starts 0)
    times["update, sb3-contrib's TQC"] = _seconds_per_call(lambda: TQC.train(model, 1, hp["batch_size"]), seconds)
    times["update, SmoothTQC (closed form)"] = _seconds_per_call(lambda: model.train(1, hp["batch_size"]), seconds)
    print(f"\n| TQC, batch {hp['batch_size']}, {torch.get_num_threads()} torch threads | ms per call | "
          "× sb3-contrib |\n|---|---:|---:|")
    for label, t in times.items():
        base = times["loss, sb3-contrib" if label.startswith("loss") else "update, sb3-contrib's TQC"]
        print(f"| {label} | {1e3 * t:.1f} | {base / t:.2f} |")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n-envs", type=int, default=256)
    p.add_argument("--seconds", type=float, default=10.0, help="minimum seconds per env-only / inference figure")
    p.add_argument("--train-steps", type=int, default=409_600, help="RL steps per env + training figure")
    p.add_argument("--e2e-steps", type=int, default=1_024_000, help="RL steps of the end-to-end train command")
    p.add_argument("--sim-threads", type=int, default=None, help="numba threads (default: numba's)")
    p.add_argument("--only", choices=["tqc-loss"], default=None, help="one figure only: TQC's critic loss")
    args = p.parse_args(argv)
    import numba
    import torch

    if args.sim_threads:
        numba.set_num_threads(args.sim_threads)
    torch.set_num_threads(numba.get_num_threads())  # python -m train's default: torch takes the simulator's cores
    if args.only == "tqc-loss":
        tqc_loss(args.seconds)
        return 0
    n = args.n_envs
    print(f"# bench_train: {platform.node()} {os.cpu_count()} CPUs, numba threads {numba.get_num_threads()}, "
          f"torch threads {torch.get_num_threads()}, {n} envs, field + M4, hold 5 (one RL step = 50 ms)", flush=True)
    rows: list[tuple[str, float]] = []

    def add(label: str, rate: float) -> None:
        rows.append((label, rate))
        print(f"  {label}: {rate:,.0f} RL steps/s", flush=True)

    add("env only, ResidualEnv (1 env)", env_only_single(args.seconds))
    add("env only, ResidualVecEnv, 16 envs", env_only(16, args.seconds))
    add(f"env only, ResidualVecEnv, {n} envs", env_only(n, args.seconds))
    for algo in ("ppo", "sac"):
        add(f"env + {algo.upper()} inference, {n} envs", env_inference(algo, n, args.seconds))
    old = {"n_steps": 400, "batch_size": 800, "n_epochs": 10}
    add("env + PPO training, old default (16 envs, batch 800, 10 epochs)",
        env_training("ppo", 16, args.train_steps // 4, old))
    add(f"env + PPO training, default ({n} envs)", env_training("ppo", n, args.train_steps))
    add(f"env + SAC training, default ({n} envs)", env_training("sac", n, args.train_steps // 4))
    out = tempfile.mkdtemp(prefix="bench_train_")
    try:
        rate, wall = end_to_end(args.e2e_steps, os.path.join(out, "run"))
    finally:
        shutil.rmtree(out, ignore_errors=True)
    add(f"default `python -m train` (PPO, {n} envs, validation included), {args.e2e_steps:,} steps in {wall:.0f} s",
        rate)
    base = rows[0][1]
    old_rate = rows[5][1]
    print("\n| configuration | RL steps/s | × ResidualEnv | × old PPO default |\n|---|---:|---:|---:|")
    for label, rate in rows:
        print(f"| {label} | {rate:,.0f} | {rate / base:.1f} | {rate / old_rate:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
