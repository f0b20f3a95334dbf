"""Environment throughput: single env, native vector env, and Gymnasium's SyncVectorEnv as baseline.

    python benchmarks/bench_env.py [--scenario paper-example-1] [--actuator ideal] [--sizes 1024 4096]

Every figure is measured in this run; the ratios compare the native vector env with
``gymnasium.vector.SyncVectorEnv`` over the same single env at the same size. Default set-up:
1 ms control period, ``ideal`` actuator, RK4 (the issue's reference configuration).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import gymnasium as gym
import numpy as np

import rov_gym
from rov_gym import ROVTrackEnv, ROVTrackVectorEnv


def time_single(kw: dict, seconds: float) -> float:
    env = ROVTrackEnv(**kw)
    env.reset(seed=0)
    a = np.full(6, 1e-3, dtype=np.float32)
    for _ in range(200):  # warm-up (compilation is cached on disk, but not the first call)
        env.step(a)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(1000):
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        n += 1000
    return n / (time.perf_counter() - t0)


def time_vector(venv: gym.vector.VectorEnv, seconds: float, min_steps: int = 3) -> float:
    venv.reset(seed=0)
    a = np.full((venv.num_envs, 6), 1e-3, dtype=np.float32)
    venv.step(a)
    n, t0 = 0, time.perf_counter()
    while n < min_steps or time.perf_counter() - t0 < seconds:
        venv.step(a)
        n += 1
    return n * venv.num_envs / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="paper-example-1")
    parser.add_argument("--actuator", default="ideal")
    parser.add_argument("--dt", type=float, default=1e-3)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1024, 4096])
    parser.add_argument("--seconds", type=float, default=2.0, help="measuring time per figure")
    args = parser.parse_args()
    kw = {"scenario": args.scenario, "actuator": args.actuator, "dt": args.dt}
    if args.actuator == "ideal":
        kw["wrench_limit"] = (200, 200, 200, 50, 50, 50)

    print(f"rovtrack {rov_gym.__version__}, Python {platform.python_version()}, numpy {np.__version__}, "
          f"{os.cpu_count()} CPUs; scenario {args.scenario}, actuator {args.actuator}, dt {args.dt} s, RK4")
    single = time_single(kw, args.seconds)
    print("\n| configuration | env-steps/s | ratio |\n|---|---:|---:|")
    print(f"| single ROVTrackEnv.step | {single:,.0f} | 1.0 (baseline) |")
    for n in args.sizes:
        sync = gym.vector.SyncVectorEnv([lambda: ROVTrackEnv(**kw) for _ in range(n)])
        sync_rate = time_vector(sync, args.seconds / 2, min_steps=2)
        sync.close()
        native = time_vector(ROVTrackVectorEnv(n, **kw), args.seconds)
        print(f"| SyncVectorEnv, {n} envs | {sync_rate:,.0f} | {sync_rate / single:.2f} x single |")
        print(f"| native ROVTrackVectorEnv, {n} envs | {native:,.0f} | {native / sync_rate:.0f} x Sync, "
              f"{native / single:.0f} x single |")


if __name__ == "__main__":
    main()
