"""``python -m train`` / ``rovtrack-train``: train a residual policy on top of M4, or a policy from scratch
(``--base none``), with SB3 PPO, SAC or TD3 on the native batched residual environment.

Examples (each shipped policy's command is recorded in ``agents/pretrained/*.json``)::

    python -m train --steps 3000000 --out runs/res0 --seed 0                 # PPO residual on M4, 256 envs
    python -m train --algo sac --base none --steps 1000000 --out runs/sac0   # SAC from scratch on ROVTrack-v0

``--steps`` is the *total* number of RL steps (transitions) of the run: ``--resume`` continues the step
count (``reset_num_timesteps=False``) from the newest of the final model and the checkpoints, up to
``--steps``. An existing output directory is never overwritten unless ``--overwrite`` is given.

Output directory::

    config.json            full configuration: algo, hyper-parameters, residual config, seeds, steps, wall time,
                           command lines of every segment, library versions
    model.zip              final SB3 model (+ replay_buffer.pkl for SAC/TD3, to resume)
    best/best_model.zip    best model by evaluation return (EvalCallback)
    checkpoints/           CheckpointCallback snapshots (+ replay buffers)
    eval_metrics.csv       one row per evaluation: steps, wall time, return, position RMSE, effort...
    eval/evaluations.npz   EvalCallback's record
    logs/run_<k>/          SB3 CSV (progress.csv) and TensorBoard logs of each segment
    learning_curve.png     evaluation RMSE / return / effort against steps
    policy_final.{json,npz}, policy_best.{json,npz}
                           exported actors, loadable with agents.residual.ResidualPolicy.load(path, env)

No ``VecNormalize`` is used: the learner's features have fixed scales (agents.residual_features), saved in config.json.
"""

from __future__ import annotations

import argparse
import json
import re
import shlex
import signal
import sys
import time
from pathlib import Path
from typing import Any

from agents.residual_features import MODULATED_PARAMETERS, ResidualConfig, ZeroPolicy
from evaluate.cli_common import (
    integer_type,
    prepare_out_dir,
    real_type,
    results_directory,
    run_checked,
    scenario_type,
)
from rov_gym.scenarios import get_scenario
from train.residual_env import RewardShaping

#: ``--base none``: no base controller, the learner's action is the whole normalised wrench (from scratch).
NO_BASE = ZeroPolicy.name


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m train", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", choices=("sac", "td3", "ppo"), default="ppo")
    p.add_argument("--base", default="M4",
                   help="base controller (a name of agents.make_policy, e.g. M4), or 'none' to learn from scratch")
    p.add_argument("--base-kwargs", type=_json_object, default={}, metavar="JSON",
                   help='base controller options, e.g. \'{"gamma": [0, 0, 0, 1.6, 1.6, 1.6]}\'')
    p.add_argument("--steps", type=integer_type(1), required=True, help="total RL steps (transitions) of the run")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--resume", action="store_true", help="continue the run in --out (step count continues)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing run directory --out (once the new run is complete)")
    p.add_argument("--seed", type=integer_type(0), default=0)
    p.add_argument("--n-envs", type=integer_type(1), default=256,
                   help="environments of the batched training env (default 256)")
    p.add_argument("--scenario", type=scenario_type, default="field")
    p.add_argument("--train-duration", type=real_type(0.0, strict_minimum=True), default=None,
                   help="training episode length (s; default the scenario's full duration, as validation runs: "
                        "M4's wound-up state after 20 s is out of the distribution of shorter episodes)")
    p.add_argument("--eval-duration", type=real_type(0.0, strict_minimum=True), default=None,
                   help="evaluation episode length (s); default the scenario's full duration")
    p.add_argument("--authority", type=real_type(0.0), nargs="+", default=None,
                   help="residual authority, fraction of the wrench range (1 or 6 values in [0, 2]; default "
                        "TRAIN_DEFAULTS)")
    p.add_argument("--hold", type=integer_type(1), default=None, help="control steps per RL step (default 5)")
    p.add_argument("--base-state", type=integer_type(0), choices=(0, 1), default=None,
                   help="1: M4's state (fuzzy term, no-fuzzy command change, surface) in the features")
    p.add_argument("--modulation", nargs="+", choices=MODULATED_PARAMETERS, default=None, metavar="PARAMETER",
                   help="M4+RL: also modulate these M4 parameters online, 6 actions each (agents.residual_features);"
                        " with it --authority may be 0")
    p.add_argument("--error-integral", type=integer_type(0), choices=(0, 1), default=None,
                   help="1: the error integrals in the features (memory for a wandering current)")
    for name in ("leakage_max", "gain_range"):
        p.add_argument("--" + name.replace("_", "-"), type=real_type(0.0, strict_minimum=True), default=None,
                       help=f"ResidualConfig.{name} (the modulation maps)")
    for name in ("reward_scale", "env_weight", "effort_weight", "l1_weight", "log_weight", "log_pos_scale",
                 "log_att_scale", "log_att_weight", "window_start", "divergence_penalty"):
        p.add_argument("--" + name.replace("_", "-"), type=real_type(0.0), default=None,
                       help=f"RewardShaping.{name} (default TRAIN_DEFAULTS)")
    p.add_argument("--hp", action="append", default=[], metavar="KEY=VALUE",
                   help="hyper-parameter override (VALUE parsed as JSON), repeatable; see train.algos.DEFAULTS")
    p.add_argument("--eval-freq", type=integer_type(0), default=250_000,
                   help="RL steps between evaluations (0: none)")
    p.add_argument("--n-eval", type=integer_type(1), default=50,
                   help="validation episodes per evaluation (the scenario's first validation seeds, one batch)")
    p.add_argument("--checkpoint-freq", type=integer_type(0), default=500_000,
                   help="RL steps between checkpoints (0: none)")
    p.add_argument("--threads", type=integer_type(1), default=1, help="torch threads (default 1)")
    p.add_argument("--sim-threads", type=integer_type(1), default=None,
                   help="numba threads of the simulator (default numba's: all cores; 1 is faster on a busy machine)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--verbose", type=integer_type(0), default=1)
    return p


def _json_object(text: str) -> dict[str, Any]:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {text!r} ({exc})") from exc
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {text!r}")
    return value


#: Defaults of ``train`` per base (ResidualConfig's and RewardShaping's own defaults where not listed); see README.
#: On M4: residual authority on the position DOFs only (1.5 of the wrench range: enough to remove M4's fuzzy term
#: where it winds up; none on attitude, which M4 already holds best), M4's state in the features, the robust
#: log tracking loss. From scratch: full authority, ROVTrack-v0's own (squared) reward plus the L1 error: from metres
#: away the log loss's gradient (2 / |e|) is too weak to pull the vehicle to the path (measured: 2 M PPO steps with
#: it left 3-14 m of position error on the validation episodes). Both: a divergence penalty above a whole
#: episode's loss (with less, PPO from scratch learned to end its episodes early).
TRAIN_DEFAULTS: dict[str, dict[str, dict[str, Any]]] = {
    "M4": {"residual": {"authority": (1.5, 1.5, 1.5, 0.0, 0.0, 0.0), "hold": 5, "base_state": True},
           "reward": {"reward_scale": 0.002, "env_weight": 0.0, "log_weight": 1.0, "divergence_penalty": 1e5}},
    NO_BASE: {"residual": {"authority": 1.0, "hold": 5, "base_state": False},
              "reward": {"reward_scale": 0.002, "env_weight": 1.0, "l1_weight": 1.0, "divergence_penalty": 1e5}},
}


def versions() -> dict[str, str]:
    from evaluate.provenance import package_versions

    return package_versions(["torch", "stable_baselines3"])


def _parse_hp(items: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise ValueError(f"--hp expects KEY=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
    return out


def _latest(out: Path, config: dict[str, Any]) -> tuple[int, Path, Path | None]:
    """The newest saved model: ``(num_timesteps, model_path, replay_buffer_path_or_None)``."""
    cands: list[tuple[int, Path, Path | None]] = []
    if (out / "model.zip").exists():
        rb = out / "replay_buffer.pkl"
        cands.append((int(config.get("num_timesteps", 0)), out / "model.zip", rb if rb.exists() else None))
    for f in (out / "checkpoints").glob("model_*_steps.zip"):
        m = re.fullmatch(r"model_(\d+)_steps\.zip", f.name)
        if m:
            n = int(m.group(1))
            rb = out / "checkpoints" / f"model_replay_buffer_{n}_steps.pkl"
            cands.append((n, f, rb if rb.exists() else None))
    if not cands:
        raise SystemExit(f"--resume: no model.zip or checkpoint in {out}")
    return max(cands, key=lambda c: (c[0], c[1].name == "model.zip"))


def residual_config(args: argparse.Namespace) -> tuple[ResidualConfig, RewardShaping]:
    """The residual configuration and reward of a new run: :data:`TRAIN_DEFAULTS` with the command line's values."""
    defaults = TRAIN_DEFAULTS[NO_BASE if args.base == NO_BASE else "M4"]
    res_kwargs = dict(defaults["residual"])
    if args.authority is not None:
        res_kwargs["authority"] = args.authority[0] if len(args.authority) == 1 else tuple(args.authority)
    if args.hold is not None:
        res_kwargs["hold"] = args.hold
    if args.base_state is not None:
        res_kwargs["base_state"] = bool(args.base_state)
    if getattr(args, "modulation", None):
        res_kwargs["modulation"] = tuple(args.modulation)
    if getattr(args, "error_integral", None) is not None:
        res_kwargs["error_integral"] = bool(args.error_integral)
    for key in ("leakage_max", "gain_range"):
        if getattr(args, key, None) is not None:
            res_kwargs[key] = getattr(args, key)
    rew_kwargs = dict(defaults["reward"])
    for key in RewardShaping.__dataclass_fields__:
        if getattr(args, key, None) is not None:
            rew_kwargs[key] = getattr(args, key)
    return ResidualConfig(**res_kwargs), RewardShaping(**rew_kwargs)


def check_arguments(args: argparse.Namespace) -> None:
    """Refuse bad arguments before anything is written or trained (:func:`main` makes them exit status 2)."""
    from train.algos import hyperparameters

    out = Path(args.out)
    if args.resume:
        if not (out / "config.json").exists():
            raise ValueError(f"--resume: {out / 'config.json'} not found")
        return
    prepare_out_dir(out, args.overwrite)
    residual_config(args)
    hyperparameters(args.algo, _parse_hp(args.hp), n_envs=args.n_envs)
    n_seeds = len(get_scenario(args.scenario).validation_seeds)
    if args.eval_freq > 0 and args.n_eval > n_seeds:
        raise ValueError(f"--n-eval must be at most {n_seeds} (the validation_seeds of scenario "
                         f"{args.scenario!r}), got {args.n_eval}")


def run(args: argparse.Namespace, argv: list[str] | None = None) -> tuple[dict[str, Any], Any]:
    """Train as the command line says; returns ``(saved configuration, trained model)``.

    A new run is written atomically (:func:`evaluate.cli_common.results_directory`): into a hidden sibling of
    ``--out``, moved into place when training ends (also when interrupted: the model is saved first), so a run
    that fails leaves nothing behind and ``--overwrite`` replaces the old run only then. ``--resume`` continues
    the run in place.
    """
    if args.resume:
        result = _train(args, argv, Path(args.out))
    else:
        with results_directory(args.out, args.overwrite) as tmp:
            result = _train(args, argv, tmp)
    print(f"saved {args.out} ({result[0]['num_timesteps']} steps, {result[0]['wall_time_s']:.0f} s)", flush=True)
    return result


def _train(args: argparse.Namespace, argv: list[str] | None, out: Path) -> tuple[dict[str, Any], Any]:
    """Train into ``out`` (the run directory, or the temporary one of a new run)."""
    import torch
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.logger import configure

    from train.algos import ALGORITHMS, OFF_POLICY, build_model, hyperparameters
    from train.callbacks import EpisodeMetricsCallback, ResidualEvalCallback
    from train.envs import make_eval_env, make_train_env
    from train.export import export_actor
    from train.plot import plot_learning_curve

    torch.set_num_threads(max(1, args.threads))
    if args.sim_threads:
        import numba

        numba.set_num_threads(args.sim_threads)
    command = "python -m train " + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    if args.resume and not (out / "config.json").exists():
        raise SystemExit(f"--resume: {out / 'config.json'} not found")

    if args.resume:
        config = json.loads((out / "config.json").read_text())
        # a segment still marked running was killed before it could save: its steps live in checkpoints only
        config["segments"] = [s for s in config["segments"] if not s.get("running")]
        if config["algo"] != args.algo and "--algo" in (argv or sys.argv):
            raise SystemExit(f"--resume: the run in {out} uses --algo {config['algo']}, not {args.algo}")
        algo = config["algo"]
        residual = ResidualConfig.from_dict(config["residual"])
        reward = RewardShaping.from_dict(config.get("reward"))
        hp = config["hyperparameters"]
    else:
        algo = args.algo
        residual, reward = residual_config(args)
        hp = hyperparameters(algo, _parse_hp(args.hp), n_envs=args.n_envs)
        sc = get_scenario(args.scenario)
        config = {
            "algo": algo, "hyperparameters": hp, "residual": residual.as_dict(), "reward": reward.as_dict(),
            "base": args.base, "base_kwargs": dict(args.base_kwargs),
            "scenario": args.scenario, "dt": sc.dt, "train_duration": args.train_duration,
            "eval_duration": args.eval_duration if args.eval_duration is not None else sc.duration,
            "n_envs": args.n_envs, "seed": args.seed,
            "train_seeds": f"scenario {args.scenario!r} train_seeds ({len(sc.train_seeds)} seeds, permuted by seed)",
            "eval": {"n_episodes": args.n_eval, "validation_seeds": list(sc.validation_seeds[:args.n_eval]),
                     "eval_freq": args.eval_freq, "deterministic": True},
            "checkpoint_freq": args.checkpoint_freq, "threads": args.threads, "vecnormalize": False,
            "feature_dim": residual.feature_dim, "num_timesteps": 0, "segments": [], "wall_time_s": 0.0,
        }
    config["steps"] = int(args.steps)
    config["versions"] = versions()
    n_envs = int(config["n_envs"])
    seed = int(config["seed"])
    scenario = config["scenario"]
    algo_cls = ALGORITHMS[algo]

    start_steps = 0
    if args.resume:
        start_steps, model_path, rb_path = _latest(out, config)
    base, base_kwargs = config.get("base", "M4"), config.get("base_kwargs", {})
    train_env = make_train_env(n_envs, residual, reward=reward, scenario=scenario,
                               train_duration=config["train_duration"], base=base, base_kwargs=base_kwargs,
                               seed=seed + start_steps)
    ev = config["eval"]
    eval_env = (make_eval_env(ev["n_episodes"], residual, reward=reward, scenario=scenario, base=base,
                              base_kwargs=base_kwargs, duration=config["eval_duration"])
                if ev["eval_freq"] > 0 else None)
    if args.resume:
        model = algo_cls.load(model_path, env=train_env, device="cpu")
        if algo in OFF_POLICY and rb_path is not None:
            model.load_replay_buffer(rb_path)
        print(f"resuming {algo} from {model_path} at {model.num_timesteps} steps", flush=True)
    else:
        model = build_model(algo, train_env, hp, seed=seed)
    run_index = len(config["segments"]) + 1
    formats = ["csv", "tensorboard"] + (["stdout"] if args.verbose >= 2 else [])
    model.set_logger(configure(str(out / "logs" / f"run_{run_index}"), formats))

    callbacks: list[Any] = [EpisodeMetricsCallback()]
    if eval_env is not None:
        callbacks.append(ResidualEvalCallback(
            eval_env, n_eval_episodes=ev["n_episodes"], eval_freq=max(ev["eval_freq"] // n_envs, 1),
            log_path=str(out / "eval"), best_model_save_path=str(out / "best"), deterministic=True,
            verbose=args.verbose, warn=False, csv_path=out / "eval_metrics.csv",
            wall_time_offset=float(config["wall_time_s"])))
    if config["checkpoint_freq"] > 0:
        callbacks.append(CheckpointCallback(max(config["checkpoint_freq"] // n_envs, 1), str(out / "checkpoints"),
                                            name_prefix="model", save_replay_buffer=algo in OFF_POLICY))

    remaining = max(0, int(args.steps) - int(model.num_timesteps))
    segment = {"command": command, "start_timesteps": int(model.num_timesteps),
               "started_at": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    running = {**config, "segments": [*config["segments"], {**segment, "running": True}]}
    (out / "config.json").write_text(json.dumps(running, indent=2) + "\n")
    t0 = time.time()
    interrupted = False

    def _term(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, _term)
    try:
        if remaining > 0:
            model.learn(total_timesteps=remaining, callback=CallbackList(callbacks), reset_num_timesteps=False,
                        progress_bar=not args.no_progress, tb_log_name=f"run_{run_index}")
    except KeyboardInterrupt:
        interrupted = True
        print("interrupted: saving the model", flush=True)
    finally:
        signal.signal(signal.SIGTERM, old)
    wall = time.time() - t0

    model.save(out / "model.zip")
    if algo in OFF_POLICY:
        model.save_replay_buffer(out / "replay_buffer.pkl")
    segment.update({"end_timesteps": int(model.num_timesteps), "wall_time_s": round(wall, 2),
                    "interrupted": interrupted})
    config["segments"].append(segment)
    config["num_timesteps"] = int(model.num_timesteps)
    config["wall_time_s"] = round(float(config["wall_time_s"]) + wall, 2)
    (out / "config.json").write_text(json.dumps(config, indent=2) + "\n")

    provenance = {"training_command": command, "commands": [s["command"] for s in config["segments"]],
                  "seed": seed, "steps": config["num_timesteps"], "wall_time_s": config["wall_time_s"],
                  "scenario": scenario, "dt": config["dt"], "train_duration": config["train_duration"],
                  "n_envs": n_envs, "hyperparameters": hp, "versions": config["versions"]}
    export_actor(model, out / "policy_final", residual.as_dict(), base=base, base_kwargs=base_kwargs,
                 metadata={**provenance, "which": "final"})
    best = out / "best" / "best_model.zip"
    if best.exists():
        best_model = algo_cls.load(best, device="cpu")
        export_actor(best_model, out / "policy_best", residual.as_dict(), base=base, base_kwargs=base_kwargs,
                     metadata={**provenance, "which": "best", "steps_of_best": int(best_model.num_timesteps)})
    plot_learning_curve(out / "eval_metrics.csv", out / "learning_curve.png",
                        title=f"{algo.upper()} {'from scratch' if base == NO_BASE else 'residual on ' + base}, "
                              f"{scenario}, seed {seed}")
    train_env.close()
    if eval_env is not None:
        eval_env.close()
    return config, model


def main(argv: list[str] | None = None) -> int:
    """One training run (``python -m train``; ``--sweep`` is dispatched by :mod:`train.__main__`)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    status = run_checked(parser, lambda: check_arguments(args))  # one line, exit status 2
    if status:
        return status
    run(args, argv)
    return 0
