"""Wall time of the suite's benchmark command, end to end (imports, validation, simulation, statistics, outputs).

    python benchmarks/bench_benchmark.py [--out DIR] [extra arguments of python -m evaluate benchmark]

Runs ``python -m evaluate benchmark --policies`` M1-M4, the three one-line M4 variants (the last one, leakage on
x, y, z only, is where ``M4+RL``'s training starts) and the shipped learned policies
on every task's test seeds in a
fresh process (as a user would) and prints its wall time, the machine's CPU count and the load average before
and after (on a shared machine the figure depends on the other jobs).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
POLICIES = ("M1", "M2", "M3", "M4", "M4:leakage=1", "M4:gamma=(0,0,0,1.6,1.6,1.6)", "M4:leakage=(1,1,1,0,0,0)", "M4+RL",
            "M4+residual", "PPO", "SAC")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=None, help="results directory (default: a temporary one)")
    args, extra = parser.parse_known_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp) / "benchmark"
        command = [sys.executable, "-m", "evaluate", "benchmark", "--policies", *POLICIES, "--out", str(out),
                   "--overwrite", "--no-progress", *extra]
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        print(done.stdout)
        if done.returncode:
            print(done.stderr, file=sys.stderr)
            return done.returncode
        print(f"wall time {wall:.1f} s for `{' '.join(['python', *command[1:]])}` on {os.cpu_count()} CPUs "
              f"(load average {load0:.2f} before, {os.getloadavg()[0]:.2f} after)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
