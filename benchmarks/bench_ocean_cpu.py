"""CPU time of one vector-env step of each ocean tier against ``field``, measured in the same run.

    python benchmarks/bench_ocean_cpu.py [--envs 2048] [--steps 100] [--rounds 3]

One numba thread, ``time.process_time`` (CPU seconds of this process, less sensitive than wall time to the
other jobs of a shared machine), zero actions, the best of ``--rounds`` alternating rounds per tier. Prints the
milliseconds per step, the ratio to ``field``, and the per-environment cost of each tier's models above ``field``
(the navigation step: ``ocean-nav`` minus ``ocean-waves``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rov_gym import TIERS, ROVTrackVectorEnv  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", type=int, default=2048)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args(argv)
    numba.set_num_threads(1)
    names = ["field", *TIERS]
    envs = {name: ROVTrackVectorEnv(args.envs, name) for name in names}
    action = np.zeros((args.envs, 6))
    for venv in envs.values():  # compile and warm up
        venv.reset(seed=0)
        for _ in range(20):
            venv.step(action)
    best = {name: np.inf for name in names}
    for _ in range(args.rounds):
        for name, venv in envs.items():
            t0 = time.process_time()
            for _ in range(args.steps):
                venv.step(action)
            best[name] = min(best[name], (time.process_time() - t0) / args.steps)
    print(f"{args.envs} envs, 1 thread, best of {args.rounds} x {args.steps} steps (CPU time)")
    for name in names:
        extra = (best[name] - best["field"]) / args.envs * 1e6
        print(f"{name:14s} {1e3 * best[name]:7.2f} ms/step  {best[name] / best['field']:5.2f} x field  "
              f"{extra:+6.2f} us/env-step over field")
    nav = (best["ocean-nav"] - best["ocean-waves"]) / args.envs * 1e6
    print(f"navigation step (ocean-nav - ocean-waves): {nav:.2f} us/env-step")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
