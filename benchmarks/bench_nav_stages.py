"""CPU time of the navigation stage's two parts, the sensors and the filter, per environment and step.

    python benchmarks/bench_nav_stages.py [--envs 2048] [--scenario ocean-fault] [--rounds 7]

One numba thread, ``time.process_time``. After 150 steps of zero actions, each part's compiled range function
(``rov_gym._ocean_kernels._sample_range`` and ``_estimator_range``) is called on every environment 100 times per
round with the step counter walked forward, so that every sensor's rate and the USBL fixes occur as in an
episode; prints the median and the best round of each, beside the whole vector-env step.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rov_gym import ROVTrackVectorEnv  # noqa: E402
from rov_gym import _ocean_kernels as ok  # noqa: E402

CALLS = 100


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", type=int, default=2048)
    parser.add_argument("--scenario", default="ocean-fault", help="a scenario with the estimator (an ocean tier)")
    parser.add_argument("--rounds", type=int, default=7)
    args = parser.parse_args(argv)
    numba.set_num_threads(1)
    n = args.envs
    env = ROVTrackVectorEnv(n, args.scenario)
    o = env.sim.ocean
    if o is None or o.mode != ok.MODE_ESTIMATOR:
        raise SystemExit(f"bench_nav_stages: scenario {args.scenario!r} has no navigation filter")
    env.reset(seed=0)
    action = np.zeros((n, 6))
    for _ in range(150):
        env.step(action)
    active, count = np.ones(n, dtype=np.bool_), env.sim.step_count
    new = np.zeros((n, ok.N_SENSORS), dtype=np.bool_)
    h = o.nav_cfg[ok.NC_DT]
    r_dvl, r_depth = ok.measurement_variances(o.sens_cfg)

    def sensors() -> None:
        ok._sample_range(0, n, active, count, o.truth, o.sens_cfg, o.nav_cfg[ok.NC_DEPTH], o.bias, o.held, o.valid,
                         o.bad, o.rng, new)

    def estimator() -> None:
        ok._estimator_range(0, n, active, count, new, o.held, o.sens_cfg, o.nav_cfg, o.est, o.est_P, o.hist, o.fix,
                            h, r_dvl, r_depth)

    def whole_step() -> None:
        env.step(action)

    parts: tuple[tuple[str, Callable[[], None], bool], ...] = (
        ("sensors", sensors, True), ("filter", estimator, True), ("whole vector-env step", whole_step, False))
    print(f"{n} envs, `{args.scenario}`, 1 thread, {args.rounds} rounds of {CALLS} calls (CPU time)")
    for name, part, walk in parts:
        part()
        costs = []
        for _ in range(args.rounds):
            cost = 0.0
            for _ in range(CALLS):
                if walk:
                    count += 1
                t0 = time.process_time()
                part()
                cost += time.process_time() - t0
            if walk:
                count -= CALLS
            costs.append(cost / CALLS / n * 1e6)
        print(f"{name:24s} {np.median(costs):.3f} us/env-step (best {min(costs):.3f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
