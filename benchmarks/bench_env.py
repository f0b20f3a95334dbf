"""Speed of every workflow, in one run: env only, env + controller, evaluate end to end.

    python benchmarks/bench_env.py [--seconds 1.0] [--sizes 1024 4096] [--docs docs/performance.md] [--only suite|ocean]

Every figure is measured in this run, in env-steps per second (one control period of one vehicle),
per core (divided by the threads the configuration uses) and as a real-time factor (simulated
seconds per wall second, summed over the vehicles). Ratios are against the baseline measured in
the same run: the bare single ``ROVTrackEnv.step``, and for the vector env also Gymnasium's
``SyncVectorEnv`` over the same single env. ``--docs`` rewrites the table between the
``<!-- speed-table -->`` markers of that file. Set-up of the env rows: ``paper-example-1``, 1 ms
control period, ``ideal`` actuator, RK4; controller and evaluate rows: ``paper-example-2`` (von
Benzon's thrusters, helix); suite rows: every ``suite-*`` task against ``field`` (T200, 10 ms), without a
controller, each paired with ``field`` in alternating rounds.

On a shared machine take the ratios (measured minutes apart at most) rather than the absolute
figures; the load average is printed before and after.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import sys
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import rov_gym  # noqa: E402
from agents import make_policy  # noqa: E402
from rov_gym import ROVTrackEnv, ROVTrackVectorEnv  # noqa: E402
from rov_gym.kernel_dispatch import PARALLEL_THRESHOLD  # noqa: E402

ENV_KW = {"scenario": "paper-example-1", "actuator": "ideal", "dt": 1e-3, "wrench_limit": (200, 200, 200, 50, 50, 50)}
CTRL_SCENARIO = "paper-example-2"
#: The reference-suite rows: per-episode families (batched NumPy per step) against field's shared table.
SUITE_TASKS = ("suite-helix", "suite-lemniscate", "suite-lissajous", "suite-waypoints", "suite-survey", "suite-station",
               "suite-mixed")
SUITE_ROUNDS = 5
TABLE_START, TABLE_END = "<!-- speed-table:start -->", "<!-- speed-table:end -->"


def steps_per_second(step: Callable[[], object], steps_per_call: int, seconds: float, min_calls: int = 3) -> float:
    """Best of three timing windows of ``seconds / 3`` each (after a warm-up call): env-steps per second."""
    step()
    best = 0.0
    for _ in range(3):
        calls, t0 = 0, time.perf_counter()
        while calls < min_calls or time.perf_counter() - t0 < seconds / 3:
            step()
            calls += 1
        best = max(best, calls * steps_per_call / (time.perf_counter() - t0))
    return best


def single_loop(env: gym.Env, policy: object | None, block: int = 200) -> Callable[[], None]:
    """``block`` steps of a single env (with ``policy.predict`` if given), resetting at episode ends."""
    obs, _ = env.reset(seed=0)
    state = {"obs": obs, "start": np.array([True])}
    zero = np.full(6, 1e-3, dtype=np.float32)

    def run() -> None:
        obs, start = state["obs"], state["start"]
        for _ in range(block):
            action = zero if policy is None else policy.predict(obs, episode_start=start)[0]
            obs, _, terminated, truncated, _ = env.step(action)
            start = np.array([terminated or truncated])
            if start[0]:
                obs, _ = env.reset()
        state["obs"], state["start"] = obs, start

    return run


def vector_loop(venv: gym.vector.VectorEnv, policy: object | None) -> Callable[[], None]:
    obs, _ = venv.reset(seed=0)
    state = {"obs": obs, "start": np.ones(venv.num_envs, dtype=bool)}
    zero = np.full((venv.num_envs, 6), 1e-3, dtype=np.float32)

    def run() -> None:
        action = zero if policy is None else policy.predict(state["obs"], episode_start=state["start"])[0]
        obs, _, terminated, truncated, _ = venv.step(action)
        state["obs"], state["start"] = obs, terminated | truncated

    return run


def threads_for(n_envs: int, *choosers: object) -> int:
    """Threads a configuration ran on: numba's, if a kernel chose its threaded version (see kernel_dispatch)."""
    if n_envs < PARALLEL_THRESHOLD:
        return 1
    threaded = any(getattr(c, "using_threads", True) for c in choosers) if choosers else True
    return numba.get_num_threads() if threaded else 1


def evaluate_rate(policy: str, seeds: int, duration: float) -> tuple[float, int, float]:
    """``evaluate.engine.runner.run`` end to end (env, policy, recording, metrics): (env-steps/s, steps, dt)."""
    from evaluate.engine.runner import RunSpec, run

    spec = RunSpec(CTRL_SCENARIO, policy, seeds=tuple(range(seeds)), overrides={"duration": duration})
    run(RunSpec(CTRL_SCENARIO, policy, seeds=(0,), overrides={"duration": 0.01}))  # warm-up (compilation)
    t0 = time.perf_counter()
    result = run(spec)
    wall = time.perf_counter() - t0
    steps = int(result.steps)  # summed over the episodes
    return steps / wall, steps, rov_gym.get_scenario(CTRL_SCENARIO).dt


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=1.5, help="measuring time per figure")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1024, 4096])
    parser.add_argument("--eval-duration", type=float, default=10.0, help="simulated s of each evaluate run")
    parser.add_argument("--docs", type=Path, help="rewrite the speed table of this page (docs/performance.md)")
    parser.add_argument("--only", choices=("suite", "ocean"), help="measure only this section")
    args = parser.parse_args(argv)
    sec = args.seconds
    load0 = os.getloadavg()
    header = (f"rovtrack {rov_gym.__version__}, Python {platform.python_version()}, numpy {np.__version__}, "
              f"numba {numba.__version__} ({numba.get_num_threads()} threads), {os.cpu_count()} CPUs, "
              f"load average {load0[0]:.2f}")
    print(header, flush=True)
    dt_env = ENV_KW["dt"]
    dt_ctrl = rov_gym.get_scenario(CTRL_SCENARIO).dt
    rows: list[tuple[str, str, float, int, float, str]] = []  # section, name, rate, cores, dt, ratio text

    def add(section: str, name: str, rate: float, cores: int, dt: float, ratio: str) -> None:
        rows.append((section, name, rate, cores, dt, ratio))
        print(f"  {section:12s} {name:52s} {rate:14,.0f} env-steps/s", flush=True)

    # ---------------------------------------------------------------- ocean tiers against field
    if args.only in (None, "ocean"):
        ocean_rows(add, sec, max(args.sizes))
    if args.only == "ocean":
        print_table(rows, header, args.docs)
        return

    # ---------------------------------------------------------------- env only
    if args.only is None:
        base = steps_per_second(single_loop(ROVTrackEnv(**ENV_KW), None), 200, sec)
        add("env", "single `ROVTrackEnv.step`", base, 1, dt_env, "1.0 (baseline)")
        made = steps_per_second(single_loop(gym.make("ROVTrack-v0", **ENV_KW), None), 200, sec)
        add("env", "single `gym.make(\"ROVTrack-v0\")`", made, 1, dt_env, f"{made / base:.2f} × single")
        for n in args.sizes:
            sync = gym.vector.SyncVectorEnv([lambda: ROVTrackEnv(**ENV_KW) for _ in range(n)])
            sync_rate = steps_per_second(vector_loop(sync, None), n, sec / 2, min_calls=2)
            sync.close()
            add("env", f"`SyncVectorEnv`, {n} envs", sync_rate, 1, dt_env, f"{sync_rate / base:.2f} × single")
            native_env = ROVTrackVectorEnv(n, **ENV_KW)
            native = steps_per_second(vector_loop(native_env, None), n, sec)
            add("env", f"native `ROVTrackVectorEnv`, {n} envs", native, threads_for(n, native_env.sim._step_kernel),
                dt_env, f"{native / sync_rate:.0f} × Sync, {native / base:.0f} × single")

        # ---------------------------------------------------------------- env + controller
        ctrl_env = gym.make("ROVTrack-v0", scenario=CTRL_SCENARIO)
        bare = steps_per_second(single_loop(ctrl_env, None), 200, sec)
        add("env + M4", f"single `gym.make`, no controller ({CTRL_SCENARIO})", bare, 1, dt_ctrl, "1.0 (baseline)")
        for backend in ("numpy", "numba"):
            pol = make_policy("M4", ctrl_env, backend=backend)
            rate = steps_per_second(single_loop(ctrl_env, pol), 200, sec)
            add("env + M4", f"single `gym.make` + `M4.predict` ({backend})", rate, 1, dt_ctrl,
                f"{rate / bare:.2f} × no controller")
        for n in args.sizes:
            venv = ROVTrackVectorEnv(n, CTRL_SCENARIO)
            bare_n = steps_per_second(vector_loop(venv, None), n, sec)
            add("env + M4", f"native vector env, {n} envs, no controller", bare_n,
                threads_for(n, venv.sim._step_kernel), dt_ctrl, f"{bare_n / bare:.0f} × single")
            m4 = make_policy("M4", venv)
            rate = steps_per_second(vector_loop(venv, m4), n, sec)
            add("env + M4", f"native vector env, {n} envs + batched `M4.predict`", rate,
                threads_for(n, venv.sim._step_kernel, m4._kernel), dt_ctrl, f"{rate / bare_n:.2f} × no controller")

    # ---------------------------------------------------------------- reference suite against field
    # field and each task measured back to back, SUITE_ROUNDS times, with the serial kernel for both (the
    # dispatcher's choice would add its own noise); the ratio is the median of the rounds' ratios.
    for n in args.sizes:
        field_env = ROVTrackVectorEnv(n, "field")
        field_env.sim._step_kernel.force = "serial"
        field_loop = vector_loop(field_env, None)
        field_rates = []
        for task in SUITE_TASKS:
            suite_env = ROVTrackVectorEnv(n, task)
            suite_env.sim._step_kernel.force = "serial"
            suite_loop = vector_loop(suite_env, None)
            rates, ratios = [], []
            for _ in range(SUITE_ROUNDS):
                f = steps_per_second(field_loop, n, sec / SUITE_ROUNDS)
                r = steps_per_second(suite_loop, n, sec / SUITE_ROUNDS)
                field_rates.append(f)
                rates.append(r)
                ratios.append(f / r)
            add("suite", f"native vector env, {n} envs, `{task}` (serial kernel)", float(np.median(rates)), 1,
                suite_env.dt, f"{np.median(ratios):.2f} × field's time per step (median of {SUITE_ROUNDS} paired "
                              f"rounds, {min(ratios):.2f}–{max(ratios):.2f})")
        add("suite", f"native vector env, {n} envs, `field` (serial kernel, shared helix table)",
            float(np.median(field_rates)), 1, field_env.dt, "1.0 (baseline)")

    # ---------------------------------------------------------------- evaluate end to end
    if args.only is None:
        for seeds in (1, 16):
            rate, steps, dt = evaluate_rate("M4", seeds, args.eval_duration)
            add("evaluate", f"`evaluate.engine.runner.run` M4, {seeds} seed(s) × {args.eval_duration:g} s", rate,
                threads_for(seeds), dt, f"{rate / bare:.2f} × single env")

    print_table(rows, header, args.docs)


def ocean_rows(add: Callable[..., None], sec: float, n: int) -> None:
    """Each ocean tier (every model on in ``ocean-fault``) against ``field``, ``n`` envs and the single env.

    ``field`` is measured before and after the tiers; the ratios are against the mean of the two.
    """
    dt = rov_gym.get_scenario("field").dt
    rates: dict[str, list[float]] = {}
    singles: dict[str, list[float]] = {}
    for name in ("field", *rov_gym.TIERS, "field"):
        venv = ROVTrackVectorEnv(n, name)
        rates.setdefault(name, []).append(steps_per_second(vector_loop(venv, None), n, sec))
        singles.setdefault(name, []).append(steps_per_second(single_loop(ROVTrackEnv(name), None), 200, sec))
    base, base1 = float(np.mean(rates["field"])), float(np.mean(singles["field"]))
    for name in ("field", *rov_gym.TIERS):
        rate, single = float(np.mean(rates[name])), float(np.mean(singles[name]))
        add("ocean", f"native vector env, {n} envs, `{name}`", rate, numba.get_num_threads(), dt,
            f"{rate / base:.2f} × field")
        add("ocean", f"single `ROVTrackEnv`, `{name}`", single, 1, dt, f"{single / base1:.2f} × field")


def print_table(rows: list, header: str, docs: Path | None) -> None:
    load1 = os.getloadavg()
    print(f"\nload average after: {load1[0]:.2f}\n")
    lines = [f"Measured by `python benchmarks/bench_env.py` ({header}; after: {load1[0]:.2f}).", "",
             "| workflow | configuration | env-steps/s | threads | per core | real-time factor | ratio |",
             "|---|---|---:|---:|---:|---:|---|"]
    for section, name, rate, cores, dt, ratio in rows:
        lines.append(f"| {section} | {name} | {rate:,.0f} | {cores} | {rate / cores:,.0f} | {rate * dt:,.0f} | "
                     f"{ratio} |")
    table = "\n".join(lines)
    print(table)
    if docs is not None:
        text = docs.read_text()
        pattern = re.compile(re.escape(TABLE_START) + ".*?" + re.escape(TABLE_END), re.S)
        if not pattern.search(text):
            raise SystemExit(f"{docs} has no {TABLE_START} ... {TABLE_END} markers")
        docs.write_text(pattern.sub(lambda _: f"{TABLE_START}\n{table}\n{TABLE_END}", text))
        print(f"\nwrote the table into {docs}")


if __name__ == "__main__":
    main()
