"""The long kill-and-resume check: ``python -m train`` runs SIGKILLed many times, at random moments, then resumed.

    python benchmarks/kill_resume.py [--algos ppo sac] [--kills 6] [--steps 20000] [--n-envs 8] [--seed 0]
    python benchmarks/kill_resume.py --sweep        # a killed train.sweep, resumed with --resume

Each run (small networks, 2 s episodes, a checkpoint and a validation every ``--every`` steps) is killed
``--kills`` times: half of the kills at a named point of :mod:`train.faults` drawn at random (a step, an atomic
file write, a checkpoint, a validation; which passage of it drawn too), half after a random delay with no hook
at all (wherever the process happens to be). After every kill it is resumed with ``python -m train --out DIR
--resume``; the last resume runs to the end. The run is then checked with :func:`train.rundir.check_run_directory`
(complete at the requested steps, every model and checkpoint loads with the steps its name says, one
learning-curve row per scheduled evaluation, no temporary file). It prints per algorithm: the kills (where, at
which step the next run restarted: the newest complete checkpoint) and the wall time against an unbroken run of
the same command measured in the same invocation.

``--sweep`` runs a 2-trial ``python -m train.sweep`` (one trial at a time), SIGKILLs its process group (driver,
Ray, the trial's training process) inside the first trial's second checkpoint, resumes it with the same command
plus ``--resume`` (Ray Tune's ``Tuner.restore``) and checks: status ``done``, both trials finished, the killed
trial's training run resumed from its first checkpoint, and both trial runs pass ``check_run_directory``.

This is a script, not a test: it takes minutes (``tests/test_kill_resume.py`` holds the fast variants).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from train.faults import POINTS, start_pausing  # noqa: E402
from train.rundir import check_run_directory  # noqa: E402

TINY = {"sac": ['net_arch={"pi": [32], "qf": [32]}', "learning_starts=500", "batch_size=128", "buffer_size=100000"],
        "td3": ['net_arch={"pi": [32], "qf": [32]}', "learning_starts=500", "batch_size=128", "buffer_size=100000"],
        "ppo": ['net_arch={"pi": [32], "vf": [32]}', "n_steps=50", "batch_size=200", "n_epochs=2"]}


def command(algo: str, out: Path, steps: int, n_envs: int, every: int) -> list[str]:
    args = [sys.executable, "-m", "train", "--algo", algo, "--out", str(out), "--steps", str(steps), "--n-envs",
            str(n_envs), "--train-duration", "2", "--eval-duration", "2", "--eval-freq", str(every), "--n-eval", "4",
            "--checkpoint-freq", str(every), "--no-progress", "--verbose", "0", "--sim-threads", "1"]
    for hp in TINY[algo]:
        args += ["--hp", hp]
    return args


def kill_once(argv: list[str], log: Path, rng: random.Random, hooked: bool, steps_per_interval: int) -> str:
    """Run ``argv`` and SIGKILL it (at a random hook passage, or after a random delay); returns where.

    The passage is drawn within a process's first three checkpoint intervals (each process counts its own
    passages), so that the kill comes before the run ends."""
    passages = {"step": 3 * steps_per_interval, "write": 12, "checkpoint": 3, "eval": 3}
    point = rng.choice(POINTS)
    pause = f"{point}:{rng.randint(1, passages[point])}" if hooked else None
    delay = rng.uniform(15.0, 40.0)
    proc, flag = start_pausing(argv, log, pause)
    t0 = time.time()
    while proc.poll() is None:
        if (pause and flag.exists()) or (not pause and time.time() - t0 > delay):
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            return f"at {pause}" if pause else f"after {delay:.1f} s"
        if pause and time.time() - t0 > 600:
            break
        time.sleep(0.05)
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        return f"after 600 s ({pause} not reached)"
    return f"not killed: ended with status {proc.returncode} ({pause or 'no hook'})"


def resumed_from(log: Path) -> str:
    for line in log.read_text().splitlines():
        if line.startswith("resuming ") or "starts again from step 0" in line:
            return line.rsplit(" at ", 1)[-1] if line.startswith("resuming ") else "0 steps"
    return "- (that run was killed before it loaded a checkpoint)"


def one_algo(algo: str, args: argparse.Namespace, work: Path, rng: random.Random) -> bool:
    unbroken = work / f"{algo}_unbroken"
    t0 = time.time()
    subprocess.run(command(algo, unbroken, args.steps, args.n_envs, args.every), cwd=ROOT, check=True,
                   stdout=subprocess.DEVNULL, env={**os.environ, "PYTHONPATH": str(ROOT)})
    wall_unbroken = time.time() - t0
    out = work / algo
    t0 = time.time()
    kills = []
    for k in range(args.kills):
        argv = command(algo, out, args.steps, args.n_envs, args.every) + (["--resume"] if k else [])
        where = kill_once(argv, work / f"{algo}_{k}.log", rng, hooked=k % 2 == 0,
                          steps_per_interval=args.every // args.n_envs)
        kills.append(where)
    final = work / f"{algo}_final.log"
    subprocess.run(command(algo, out, args.steps, args.n_envs, args.every) + ["--resume"], cwd=ROOT, check=True,
                   stdout=final.open("w"), stderr=subprocess.STDOUT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    wall_killed = time.time() - t0
    cfg = json.loads((out / "config.json").read_text())
    problems = check_run_directory(out)
    print(f"\n{algo.upper()}: {args.steps} steps, {args.kills} kills, checkpoint every {args.every} steps")
    for k, where in enumerate(kills):
        nxt = work / f"{algo}_{k + 1}.log" if k + 1 < len(kills) else final
        print(f"  kill {k + 1}: {where}; the next run resumed from {resumed_from(nxt)}")
    print(f"  segments in config.json: {len(cfg['segments'])} ({sum(bool(s.get('killed')) for s in cfg['segments'])} "
          "killed; a kill before a segment wrote config.json leaves none)")
    print(f"  wall time: unbroken {wall_unbroken:.0f} s, killed {args.kills}x and resumed {wall_killed:.0f} s "
          f"(ratio {wall_killed / wall_unbroken:.2f}, process start-ups and kill delays included)")
    print("  check_run_directory: " + ("OK" if not problems else "; ".join(problems)))
    return not problems


def killed_sweep(work: Path) -> bool:
    out = work / "sweep"
    train_args = ["--n-envs", "4", "--train-duration", "1", "--eval-duration", "1", "--eval-freq", "400", "--n-eval",
                  "2", "--checkpoint-freq", "400", "--verbose", "0", "--hp", 'net_arch={"pi": [16], "vf": [16]}',
                  "--hp", "n_steps=50", "--hp", "batch_size=100", "--hp", "n_epochs=2"]
    own = [sys.executable, "-m", "train.sweep", "--algo", "ppo", "--seeds", "0", "1", "--steps", "1200", "--out",
           str(out), "--select-episodes", "2", "--select-duration", "1", "--which", "final", "--verbose", "0",
           "--max-concurrent", "1"]
    t0 = time.time()
    proc, flag = start_pausing([*own, "--", *train_args], work / "sweep_1.log", "checkpoint:2")
    while not flag.exists():
        if proc.poll() is not None:
            print((work / "sweep_1.log").read_text()[-3000:])
            return False
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    killed_at = time.time() - t0
    status = json.loads((out / "sweep.json").read_text())["status"]
    t0 = time.time()
    res = subprocess.run([*own, "--resume", "--", *train_args], cwd=ROOT, capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    summary = json.loads((out / "sweep.json").read_text())
    segments = {t["name"]: json.loads((Path(t["dir"]) / "config.json").read_text())["segments"]
                for t in summary["trials"]}
    problems = [p for t in summary["trials"] for p in check_run_directory(t["dir"])]
    print(f"\nsweep: killed after {killed_at:.0f} s (status then: {status}); --resume exited {res.returncode} after "
          f"{time.time() - t0:.0f} s: status {summary['status']}, {len(summary['trials'])} finished, "
          f"{len(summary['unfinished_trials'])} unfinished, {len(summary['failed_trials'])} failed")
    for name, segs in segments.items():
        print(f"  trial {name}: segments " + ", ".join(
            f"from {s['start_timesteps']}" + (f" (killed; resumed from {s.get('resumed_from_timesteps')})"
                                              if s.get("killed") else "") for s in segs))
    print("  check_run_directory of the trials: " + ("OK" if not problems else "; ".join(problems)))
    killed = [s for segs in segments.values() for s in segs if s.get("killed")]
    return (res.returncode == 0 and summary["status"] == "done" and len(summary["trials"]) == 2 and not problems
            and [s.get("resumed_from_timesteps") for s in killed] == [400])


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--algos", nargs="+", default=["ppo", "sac"], choices=sorted(TINY))
    p.add_argument("--kills", type=int, default=6)
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--every", type=int, default=2_000, help="steps between checkpoints and validations")
    p.add_argument("--n-envs", type=int, default=8)
    p.add_argument("--seed", type=int, default=0, help="seed of the kill moments")
    p.add_argument("--keep", action="store_true", help="keep the run directories (printed)")
    p.add_argument("--sweep", action="store_true", help="the killed-sweep check instead (needs ray)")
    args = p.parse_args()
    rng = random.Random(args.seed)
    work = Path(tempfile.mkdtemp(prefix="kill_resume_"))
    print(f"{sys.executable}; runs in {work}; kill seed {args.seed}")
    try:
        ok = killed_sweep(work) if args.sweep else all([one_algo(algo, args, work, rng) for algo in args.algos])
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
