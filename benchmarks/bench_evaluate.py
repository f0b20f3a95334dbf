"""Where the evaluation's time goes: environment step, each controller's predict, the runner's recording.

    python benchmarks/bench_evaluate.py [--steps 3000] [--rows 1 3]

Prints microseconds per call for a batch of ``rows`` environments of paper-example-2 (benzon) and
the cost of a full :func:`evaluate.runner.run` per control step. The paper reproduction makes
about 0.8 million predict calls, so a controller's per-call cost dominates its wall time.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def per_call(fn, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--rows", type=int, nargs="+", default=[1, 3])
    args = ap.parse_args()

    import agents
    from evaluate.runner import RunSpec, run
    from rov_gym import ROVTrackVectorEnv

    for n in args.rows:
        env = ROVTrackVectorEnv(n, "paper-example-2", autoreset_mode="disabled")
        obs, _ = env.reset(seed=0)
        zero = np.zeros((n, 6))
        env.step(zero)
        print(f"rows={n}: env.step {per_call(lambda env=env, zero=zero: env.step(zero), args.steps):7.1f} us")
        for name in agents.POLICIES:
            pol = agents.make_policy(name, env)
            start = np.ones(n, dtype=bool)
            pol.predict(obs, episode_start=start)
            no = np.zeros(n, dtype=bool)
            us = per_call(lambda pol=pol, no=no, obs=obs: pol.predict(obs, episode_start=no), args.steps)
            print(f"rows={n}: {name}.predict {us:7.1f} us")
    for name in agents.POLICIES:
        dur = args.steps * 1e-3
        run(RunSpec("paper-example-2", name, overrides={"duration": 0.01}))  # warm-up
        t0 = time.perf_counter()
        r = run(RunSpec("paper-example-2", name, overrides={"duration": dur}))
        us = (time.perf_counter() - t0) / r.steps * 1e6
        print(f"evaluate.run {name}: {us:7.1f} us per control step (env + predict + recording + metrics)")


if __name__ == "__main__":
    main()
