"""CPU time of one step of each ocean tier against ``field``, and of the single env against ``paper-example-1``,
measured in the same run.

    python benchmarks/bench_ocean_cpu.py [--envs 2048] [--steps 4] [--rounds 30]

One numba thread, ``time.process_time`` (CPU seconds of this process, less sensitive than wall time to the
other jobs of a shared machine), zero actions. Each round times a block of ``--steps`` vector-env steps of every
tier in turn (and blocks of 300 single-env steps of ``paper-example-1``, ``field`` and ``ocean-fault``): on a
shared machine whose speed drifts within seconds, the blocks of one round see the same machine. Prints the
median (and quartiles) over the rounds of each tier's ratio to ``field``'s throughput, the per-environment cost
of each tier's models above ``field`` (medians of the per-round differences; the navigation step:
``ocean-nav`` minus ``ocean-waves``), the single envs' ratios to ``paper-example-1`` and the load average.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rov_gym import TIERS, ROVTrackEnv, ROVTrackVectorEnv  # noqa: E402

SINGLE = ("paper-example-1", "field", "ocean-fault")
SINGLE_STEPS = 300


def _block(env, action, steps: int) -> float:
    """CPU seconds of ``steps`` steps (the env reset when its episode is near its end)."""
    t0 = time.process_time()
    for _ in range(steps):
        env.step(action)
    cost = time.process_time() - t0
    sim = env.unwrapped.sim if hasattr(env, "unwrapped") else env.sim
    if int(sim.step_count.max()) + steps >= sim.n_steps:
        env.reset(seed=0)
    return cost


def _quartiles(x: list[float]) -> str:
    return f"{np.median(x):.3f} [{np.percentile(x, 25):.3f}-{np.percentile(x, 75):.3f}]"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", type=int, default=2048)
    parser.add_argument("--steps", type=int, default=4, help="vector-env steps per block")
    parser.add_argument("--rounds", type=int, default=30)
    args = parser.parse_args(argv)
    numba.set_num_threads(1)
    names = ["field", *TIERS]
    envs = {name: ROVTrackVectorEnv(args.envs, name) for name in names}
    singles = {name: ROVTrackEnv(name) for name in SINGLE}
    action, action1 = np.zeros((args.envs, 6)), np.zeros(6)
    for env, a in [*((v, action) for v in envs.values()), *((e, action1) for e in singles.values())]:
        env.reset(seed=0)  # compile and warm up
        for _ in range(20):
            env.step(a)
    cost: dict[str, list[float]] = {name: [] for name in names}
    single: dict[str, list[float]] = {name: [] for name in SINGLE}
    for _ in range(args.rounds):
        for name, venv in envs.items():
            cost[name].append(_block(venv, action, args.steps) / args.steps)
        for name, env in singles.items():
            single[name].append(_block(env, action1, SINGLE_STEPS) / SINGLE_STEPS)
    field, base = np.array(cost["field"]), np.array(single[SINGLE[0]])
    print(f"{args.envs} envs, 1 thread, {args.rounds} rounds of {args.steps} steps per tier (CPU time), load average "
          f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print("tier            ms/step  throughput x field       us/env-step over field")
    for name in names:
        c = np.array(cost[name])
        print(f"{name:14s} {1e3 * np.median(c):7.2f}  {_quartiles(list(field / c)):22s} "
              f"{np.median((c - field) / args.envs * 1e6):+6.2f}")
    nav = (np.array(cost["ocean-nav"]) - np.array(cost["ocean-waves"])) / args.envs * 1e6
    print(f"navigation step (ocean-nav - ocean-waves): {np.median(nav):.2f} us/env-step")
    for name in SINGLE:
        s = np.array(single[name])
        print(f"single {name:16s} {1e6 * np.median(s):6.1f} us/step  {_quartiles(list(base / s))} x {SINGLE[0]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
