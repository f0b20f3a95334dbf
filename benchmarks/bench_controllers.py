"""Controller cost per step for M1-M4, single and batched, beside the bare environment step.

Run::

    python benchmarks/bench_controllers.py [--n-envs 1024] [--scenario paper-example-2] [--repeat 7]

Every figure is the best (minimum, as ``timeit`` recommends on a shared machine) over ``--repeat``
timing runs of the mean per-call time (µs), measured in this one process: ``ROVTrackEnv.step`` and
``ROVTrackVectorEnv.step`` (the bare environment, no policy), then each controller's ``predict``
(compiled, and the NumPy reference ``backend="numpy"``) on observations taken from the same
environments (a single ``(31,)`` observation, and a ``(n_envs, 31)`` batch). The last column is the controller's
cost relative to the bare env step of the same batch size.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents import make_policy  # noqa: E402
from rov_gym import ROVTrackEnv, ROVTrackVectorEnv  # noqa: E402

CONTROLLERS: list[tuple[str, str, dict]] = [
    ("M1", "M1", {}),
    ("M2", "M2", {}),
    ("M3", "M3", {}),
    ("M4", "M4", {}),
    ("M4 per_dof", "M4", {"rules": "per_dof"}),
    # the NumPy reference implementations (backend="numpy"), for the same-run ratio
    ("M1 numpy", "M1", {"backend": "numpy"}),
    ("M4 numpy", "M4", {"backend": "numpy"}),
]


def time_per_call(fn: Callable[[], object], min_seconds: float, repeat: int) -> float:
    """Best over ``repeat`` runs of the mean time per call (µs); each run lasts about ``min_seconds``."""
    fn()
    t0 = time.perf_counter()
    fn()
    once = max(time.perf_counter() - t0, 1e-7)
    number = max(1, int(min_seconds / once))
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        runs.append((time.perf_counter() - t0) / number)
    return min(runs) * 1e6


def sample_observations(scenario: str, n_envs: int, warm_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """A realistic single and batched observation: the envs after ``warm_steps`` steps under M4."""
    venv = ROVTrackVectorEnv(n_envs, scenario)
    obs, _ = venv.reset(seed=0)
    m4 = make_policy("M4", venv)
    for _ in range(warm_steps):
        obs, *_ = venv.step(m4.predict(obs)[0])
    return obs[0].copy(), obs.copy()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-envs", type=int, default=1024)
    parser.add_argument("--scenario", default="paper-example-2")
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--min-seconds", type=float, default=0.2, help="duration of one timing run")
    args = parser.parse_args(argv)
    n, rep, ms = args.n_envs, args.repeat, args.min_seconds

    print(f"# controller cost per step, scenario {args.scenario!r}, batch {n}; best of {rep} runs (µs per call)")
    print(f"# python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}, "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")

    single_env = ROVTrackEnv(args.scenario)
    single_env.reset(seed=0)
    zero = np.zeros(6, dtype=np.float32)

    def single_step() -> None:
        _, _, terminated, truncated, _ = single_env.step(zero)
        if terminated or truncated:
            single_env.reset()

    vector_env = ROVTrackVectorEnv(n, args.scenario)
    vector_env.reset(seed=0)
    zeros = np.zeros((n, 6), dtype=np.float32)
    env_single = time_per_call(single_step, ms, rep)
    env_batch = time_per_call(lambda: vector_env.step(zeros), ms, rep)

    obs1, obs_n = sample_observations(args.scenario, n, warm_steps=50)
    rows = [("env step (bare)", env_single, env_batch)]
    for label, name, kw in CONTROLLERS:
        pol_1 = make_policy(name, single_env, **kw)
        pol_n = make_policy(name, vector_env, **kw)
        t1 = time_per_call(lambda p=pol_1: p.predict(obs1), ms, rep)
        tn = time_per_call(lambda p=pol_n: p.predict(obs_n), ms, rep)
        rows.append((label, t1, tn))

    header = (f"{'':18s} {'single µs':>10s} {'x env':>7s}   {f'batch {n} µs':>14s} {'µs/env':>8s} {'x env':>7s}")
    print(header)
    print("-" * len(header))
    for label, t1, tn in rows:
        print(f"{label:18s} {t1:10.1f} {t1 / env_single:7.2f}   {tn:14.1f} {tn / n:8.3f} {tn / env_batch:7.2f}")
    print("-" * len(header))
    print("x env: the controller's predict() time divided by the bare env step of the same batch size")


if __name__ == "__main__":
    main()
