"""``python -m train`` / ``rovtrack-train``: train a residual policy on top of M4, or a policy from scratch
(``--base none``), with SB3 PPO, SAC, TD3 or sb3-contrib TQC on the native batched residual environment.

Examples (each shipped policy's command is recorded in ``agents/pretrained/*.json``)::

    python -m train --steps 3000000 --out runs/res0 --seed 0                 # PPO residual on M4, 256 envs
    python -m train --algo sac --base none --steps 1000000 --out runs/sac0   # SAC from scratch on ROVTrack-v0

``--steps`` is the *total* number of RL steps (transitions) of the run: ``--resume`` continues the step
count (``reset_num_timesteps=False``) from the run's newest complete checkpoint, up to ``--steps`` (default the
run's). An existing run directory is never overwritten unless ``--overwrite`` is given, and then only once the
new run is complete (it is built in ``<out>.next``).

The run is written into its directory as it goes, each file atomically (:mod:`train.rundir`); a hard kill
(``SIGKILL``, the OOM killer, a power loss) loses at most one ``--checkpoint-freq`` interval, and
``python -m train --out DIR --resume`` continues it (``docs/reliability.md``). Output directory::

    config.json            full configuration: algo, hyper-parameters, residual config, seeds, steps, wall time,
                           command lines of every segment (a killed one marked "killed"), library versions
    COMPLETE.json          written last: the run finished (steps, wall time, versions); without it the run is
                           unfinished (evaluate, train.ship and ResidualPolicy.load say so)
    model.zip              final SB3 model (+ replay_buffer.pkl for SAC/TD3)
    best/best_model.zip    best model by validation return (best_model_<N>_steps.zip: each new best)
    checkpoints/           model_<N>_steps.zip (+ the newest model_replay_buffer_<N>_steps.pkl) and
                           checkpoint_<N>_steps.json (the manifest: the checkpoint is complete; training-seed
                           schedule, wall time); one at the end of the run too
    eval_metrics.csv       one row per evaluation: steps, wall time, return, position RMSE, effort...
    logs/run_<k>/          SB3 CSV (progress.csv) and TensorBoard logs of each segment
    learning_curve.png     evaluation RMSE / return / effort against steps
    policy_final.{json,npz}, policy_best.{json,npz}
                           exported actors, loadable with agents.residual.ResidualPolicy.load(path, env)

No ``VecNormalize`` is used: the learner's features have fixed scales (agents.residual_features), saved in
config.json; there are no normalisation statistics to checkpoint.
"""

from __future__ import annotations

import argparse
import json
import re
import shlex
import signal
import sys
import time
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.residual_features import MODULATED_PARAMETERS, ResidualConfig, ZeroPolicy
from agents.training_run import RUN_FORMAT, resume_command, training_run_state
from evaluate.cli_common import integer_type, real_type, run_checked, scenario_type
from rov_gym.ocean_tiers import TIERS
from rov_gym.scenarios import get_scenario
from train import ALGORITHM_NAMES
from train.residual_env import RewardShaping

#: ``--base none``: no base controller, the learner's action is the whole normalised wrench (from scratch).
NO_BASE = ZeroPolicy.name


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m train", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", choices=ALGORITHM_NAMES, default="ppo")
    p.add_argument("--base", default="M4",
                   help="base controller (a name of agents.make_policy, e.g. M4), or 'none' to learn from scratch")
    p.add_argument("--base-kwargs", type=_json_object, default={}, metavar="JSON",
                   help='base controller options, e.g. \'{"gamma": [0, 0, 0, 1.6, 1.6, 1.6]}\'')
    p.add_argument("--steps", type=integer_type(1), default=None,
                   help="total RL steps (transitions) of the run (required for a new run; --resume: the run's)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --out from its newest complete checkpoint (also after a kill)")
    p.add_argument("--init-from", default=None, metavar="MODEL_ZIP",
                   help="a new run whose policy starts from this saved SB3 model's weights (same algorithm and "
                        "shapes; e.g. a run's model.zip or best/best_model.zip): train on with another objective")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing run directory --out (once the new run is complete)")
    p.add_argument("--seed", type=integer_type(0), default=0)
    p.add_argument("--n-envs", type=integer_type(1), default=256,
                   help="environments of the batched training env (default 256)")
    p.add_argument("--scenario", type=scenario_type, default="field")
    p.add_argument("--conditions", choices=sorted(TIERS), default=None, metavar="TIER",
                   help="train and validate under an ocean tier's conditions on the scenario's references "
                        f"(get_scenario(scenario, conditions=TIER); one of {', '.join(sorted(TIERS))})")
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
    p.add_argument("--residual-gate", type=real_type(0.0), default=None, metavar="METRES",
                   help="ResidualConfig.residual_gate: the wrench residual fades out above this position error "
                        "(none beyond twice it; default 0: never)")
    p.add_argument("--gate-attitude", type=integer_type(0), choices=(0, 1), default=None,
                   help="ResidualConfig.gate_attitude: 0 lets --residual-gate fade X, Y, Z only (default 1: all six)")
    p.add_argument("--start-leakage", type=real_type(0.0), nargs="+", default=None, metavar="L",
                   help="with --modulation leakage: the new policy's deterministic action starts at this added "
                        "leakage (1 or 6 values, per DOF, at most leakage_max; the zero action stays M4): training "
                        "starts from M4 with sigma-modification instead of from M4")
    for name in ("reward_scale", "env_weight", "effort_weight", "excess_weight", "l1_weight", "log_weight",
                 "log_pos_scale", "log_att_scale", "log_att_weight", "window_start", "att_window_start",
                 "divergence_penalty", "rate_weight"):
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
    p.add_argument("--threads", type=integer_type(1), default=None,
                   help="torch threads (default: the simulator's, numba's or --sim-threads: the rollout and the "
                        "update take turns on the same cores)")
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
    from evaluate.engine.provenance import package_versions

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
    for key in ("leakage_max", "gain_range", "residual_gate"):
        if getattr(args, key, None) is not None:
            res_kwargs[key] = getattr(args, key)
    if getattr(args, "gate_attitude", None) is not None:
        res_kwargs["gate_attitude"] = bool(args.gate_attitude)
    rew_kwargs = dict(defaults["reward"])
    for key in RewardShaping.__dataclass_fields__:
        if getattr(args, key, None) is not None:
            rew_kwargs[key] = getattr(args, key)
    return ResidualConfig(**res_kwargs), RewardShaping(**rew_kwargs)


def start_action(args: argparse.Namespace) -> list[float] | None:
    """The deterministic action a new policy starts at (``--start-leakage``; ``None``: the zero action, M4)."""
    if getattr(args, "start_leakage", None) is None:
        return None
    residual, _ = residual_config(args)
    return initial_action(residual, args.start_leakage).tolist()


def initial_action(residual: ResidualConfig, start_leakage: Sequence[float]) -> np.ndarray:
    """The learner's action ``(action_dim,)`` whose modulation is an added leakage ``start_leakage`` (1 or 6 values)
    and nothing else: zero wrench residual, identity multipliers (the leakage map of
    :func:`agents.residual_features.modulation_multipliers` inverted: ``start_leakage / leakage_max``)."""
    if "leakage" not in residual.modulation:
        raise ValueError(f"--start-leakage needs --modulation with 'leakage', got modulation {residual.modulation!r}")
    values = np.broadcast_to(np.asarray(start_leakage, dtype=float), (6,)) if len(start_leakage) in (1, 6) else None
    if values is None:
        raise ValueError(f"--start-leakage takes 1 or 6 values, got {len(start_leakage)}")
    if np.any(values < 0) or np.any(values > residual.leakage_max):
        raise ValueError(f"--start-leakage must lie in [0, leakage_max = {residual.leakage_max:g}], "
                         f"got {list(map(float, values))}")
    action = np.zeros(residual.action_dim)
    first = residual.residual_dim + 6 * residual.modulation.index("leakage")
    action[first:first + 6] = values / residual.leakage_max
    return action


def check_arguments(args: argparse.Namespace) -> None:
    """Refuse bad arguments before anything is written or trained (:func:`main` makes them exit status 2)."""
    from train.algos import hyperparameters
    from train.rundir import plan_run

    plan_run(args.out, resume=args.resume, overwrite=args.overwrite)
    if args.resume:
        return
    if args.steps is None:
        raise ValueError("--steps is required for a new run (the total RL steps; --resume reads the run's)")
    residual_config(args)
    hyperparameters(args.algo, _parse_hp(args.hp), n_envs=args.n_envs)
    start_action(args)
    if args.init_from is not None:
        _check_init_from(args)
    n_seeds = len(get_scenario(args.scenario).validation_seeds)
    if args.eval_freq > 0 and args.n_eval > n_seeds:
        raise ValueError(f"--n-eval must be at most {n_seeds} (the validation_seeds of scenario "
                         f"{args.scenario!r}), got {args.n_eval}")


def run(args: argparse.Namespace, argv: list[str] | None = None) -> tuple[dict[str, Any], Any]:
    """Train as the command line says; returns ``(saved configuration, trained model)``.

    The run is written into its directory as it goes (:mod:`train.rundir`: every file atomic, a checkpoint
    complete once its manifest is written, ``COMPLETE.json`` last), so a hard kill loses at most one checkpoint
    interval and ``--resume`` continues from the newest complete checkpoint. ``--overwrite`` builds the new run
    in ``<out>.next`` and swaps it in when it is complete. An interrupted run (``SIGTERM``, ``SIGINT``) saves a
    checkpoint at its step and stays unfinished (``config["interrupted"]`` holds the signal).
    """
    from train.rundir import plan_run, run_lock

    target = plan_run(args.out, resume=args.resume, overwrite=args.overwrite)
    with run_lock(target.work):
        config, model = _train(args, argv, target.work, target.resume,
                               replaces=target.out if target.replaces else None)
        if config.get("interrupted"):
            print(f"interrupted at {config['num_timesteps']} of {config['steps']} steps; {target.work} holds the "
                  f"checkpoint: resume with: {resume_command(target.out)}", flush=True)
            return config, model
        target.commit()
    print(f"saved {args.out} ({config['num_timesteps']} steps, {config['wall_time_s']:.0f} s)", flush=True)
    return config, model


def _train(args: argparse.Namespace, argv: list[str] | None, out: Path, resume: bool,
           replaces: Path | None = None) -> tuple[dict[str, Any], Any]:
    """Train into ``out`` (the run directory, or the one replacing it), in named steps."""
    from stable_baselines3.common.logger import configure

    from train.rundir import write_json

    _set_threads(args)
    argv = list(argv if argv is not None else sys.argv[1:])
    command = "python -m train " + " ".join(shlex.quote(a) for a in argv)
    config = _resumed_config(args, argv, out) if resume else _new_config(args, replaces)
    if args.steps is not None:
        config["steps"] = int(args.steps)
    config["versions"] = versions()
    if resume and _already_complete(out, config):
        print(f"{out} is complete at {config['num_timesteps']} steps (--steps {config['steps']}): nothing to do",
              flush=True)
        return config, _load_final(out, config)
    checkpoint = _resume_point(out, config) if resume else None
    train_env, eval_env = _environments(config)
    model = _model(config, train_env, checkpoint)
    run_index = _next_log_index(out)
    formats = ["csv", "tensorboard"] + (["stdout"] if args.verbose >= 2 else [])
    model.set_logger(configure(str(out / "logs" / f"run_{run_index}"), formats))
    segment = {"command": command, "start_timesteps": int(model.num_timesteps), "log": f"logs/run_{run_index}",
               "started_at": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    write_json(out / "config.json", {**config, "segments": [*config["segments"], {**segment, "running": True}]})
    t0 = time.time()
    saver = _checkpoint_saver(out, train_env, float(config["wall_time_s"]), t0)
    callbacks = _callbacks(config, out, eval_env, saver, int(model.num_timesteps), args.verbose)
    signum = _learn(model, callbacks, int(config["steps"]) - int(model.num_timesteps), args, run_index)
    saved = saver(model)
    wall = time.time() - t0
    segment.update({"end_timesteps": int(model.num_timesteps), "wall_time_s": round(wall, 2),
                    "interrupted": bool(signum)})
    config["segments"].append(segment)
    config.update({"num_timesteps": int(model.num_timesteps), "wall_time_s": saved.wall_time_s,
                   "interrupted": signal.Signals(signum).name if signum else None})
    if signum:
        write_json(out / "config.json", config)
    else:
        _finish(model, config, out, saved)
    train_env.close()
    if eval_env is not None:
        eval_env.close()
    return config, model


def _set_threads(args: argparse.Namespace) -> None:
    """numba's threads (``--sim-threads``), then torch's (``--threads``, default as many as numba's)."""
    import numba
    import torch

    if args.sim_threads:
        numba.set_num_threads(args.sim_threads)
    if args.threads is None:
        args.threads = numba.get_num_threads()
    torch.set_num_threads(max(1, args.threads))


def _new_config(args: argparse.Namespace, replaces: Path | None) -> dict[str, Any]:
    """The configuration of a new run from the command line."""
    from train.algos import hyperparameters

    residual, reward = residual_config(args)
    sc = get_scenario(args.scenario)
    return {
        "run_format": RUN_FORMAT, "algo": args.algo,
        "hyperparameters": hyperparameters(args.algo, _parse_hp(args.hp), n_envs=args.n_envs),
        "residual": residual.as_dict(), "reward": reward.as_dict(),
        "base": args.base, "base_kwargs": dict(args.base_kwargs),
        "scenario": args.scenario, "conditions": args.conditions, "dt": sc.dt, "train_duration": args.train_duration,
        "eval_duration": args.eval_duration if args.eval_duration is not None else sc.duration,
        "n_envs": args.n_envs, "seed": args.seed,
        "train_seeds": f"scenario {args.scenario!r} train_seeds ({len(sc.train_seeds)} seeds, permuted by seed)",
        "eval": {"n_episodes": args.n_eval, "validation_seeds": list(sc.validation_seeds[:args.n_eval]),
                 "eval_freq": args.eval_freq, "deterministic": True},
        "checkpoint_freq": args.checkpoint_freq, "threads": args.threads, "vecnormalize": False,
        "feature_dim": residual.feature_dim, "start_action": start_action(args),
        **({"init_from": init_from_record(args.init_from)} if args.init_from is not None else {}),
        "num_timesteps": 0, "segments": [], "wall_time_s": 0.0,
        **({"replaces": str(replaces)} if replaces is not None else {}),
    }


def _check_init_from(args: argparse.Namespace) -> None:
    """``--init-from`` names a saved model of this run's algorithm with its observation, action and network."""
    from train.algos import ALGORITHMS, hyperparameters

    path = args.init_from
    if not Path(path).is_file():
        raise ValueError(f"--init-from must name a saved SB3 model (.zip), got {path!r}: no such file")
    try:
        source = ALGORITHMS[args.algo].load(path, device="cpu")
    except Exception as exc:  # SB3 raises whatever the zip's contents give (KeyError, ValueError, ...)
        raise ValueError(f"--init-from {path}: not a saved {args.algo} model ({exc})") from exc
    residual, _ = residual_config(args)
    net_arch = hyperparameters(args.algo, _parse_hp(args.hp), n_envs=args.n_envs).get("net_arch")
    theirs = {"observation": source.observation_space.shape, "action": source.action_space.shape,
              "net_arch": source.policy_kwargs.get("net_arch")}
    mine = {"observation": (residual.feature_dim,), "action": (residual.action_dim,), "net_arch": net_arch}
    for key, value in mine.items():
        if theirs[key] != value:
            raise ValueError(f"--init-from {path}: its {key} is {theirs[key]}, this run's is {value}")


def init_from_record(path: str) -> dict[str, Any]:
    """What a run started with ``--init-from`` records of its start: the model, its RL steps and the training run
    that saved it (the directory above it holding a ``config.json``; ``None`` if there is none)."""
    model = Path(path).resolve()
    with zipfile.ZipFile(model) as saved:  # SB3's zip: its "data" entry (JSON) holds the step count
        steps = int(json.loads(saved.read("data")).get("num_timesteps", 0))
    run = next((str(d) for d in (model.parent, model.parent.parent) if (d / "config.json").is_file()), None)
    return {"model": str(model), "num_timesteps": steps, "run": run}


def init_policy_from(model: Any, path: str) -> None:
    """Set ``model``'s policy weights to those of the saved model at ``path`` (same algorithm, same shapes)."""
    try:
        source = type(model).load(path, device="cpu")
    except Exception as exc:  # SB3 raises whatever the zip's contents give (KeyError, ValueError, ...)
        raise ValueError(f"--init-from {path}: not a saved {type(model).__name__} model ({exc})") from exc
    try:  # strict: torch names every missing, unexpected or differently shaped parameter
        model.policy.load_state_dict(source.policy.state_dict())
    except RuntimeError as exc:
        raise ValueError(f"--init-from {path}: its policy does not fit this run's ({exc})") from exc
    # SAC/TQC's learned entropy coefficient lives outside the policy: restarting it at its initial value (0.1, about
    # 100 x a trained one) lets the entropy bonus swamp the reward and undoes the policy it was started from.
    if getattr(model, "log_ent_coef", None) is not None and getattr(source, "log_ent_coef", None) is not None:
        import torch as th

        with th.no_grad():
            model.log_ent_coef.copy_(source.log_ent_coef)
    print(f"policy initialised from {path} ({source.num_timesteps} steps)", flush=True)


def _resumed_config(args: argparse.Namespace, argv: list[str], out: Path) -> dict[str, Any]:
    """The saved configuration of the run in ``out``; a segment still marked running was killed."""
    config = json.loads((out / "config.json").read_text())
    if config["algo"] != args.algo and "--algo" in argv:
        raise SystemExit(f"--resume: the run in {out} uses --algo {config['algo']}, not {args.algo}")
    config["segments"] = [({k: v for k, v in s.items() if k != "running"} | {"killed": True}) if s.get("running")
                          else s for s in config["segments"]]
    return config


def _already_complete(out: Path, config: dict[str, Any]) -> bool:
    state = training_run_state(out)
    return state is not None and state.complete and int(config["num_timesteps"]) >= int(config["steps"])


def _load_final(out: Path, config: dict[str, Any]) -> Any:
    from train.algos import ALGORITHMS

    return ALGORITHMS[config["algo"]].load(out / "model.zip", device="cpu")


def _resume_point(out: Path, config: dict[str, Any]) -> Any:
    """The newest complete checkpoint, after cutting the run back to it (:func:`train.rundir.rewind_to_checkpoint`);
    ``None`` (the run starts again) when a kill came before the first one."""
    from train.rundir import latest_checkpoint, rewind_to_checkpoint

    checkpoint = latest_checkpoint(out, config)
    steps = checkpoint.steps if checkpoint is not None else 0
    removed = rewind_to_checkpoint(out, steps)
    if removed:
        print(f"resume: removed what the run wrote after step {steps}: {', '.join(removed)}", flush=True)
    if config["segments"] and config["segments"][-1].get("killed"):
        config["segments"][-1]["resumed_from_timesteps"] = steps
    config["num_timesteps"] = steps
    config["wall_time_s"] = checkpoint.wall_time_s if checkpoint is not None else 0.0
    config["run_format"] = RUN_FORMAT
    if checkpoint is None:
        print(f"resume: {out} has no complete checkpoint: the run starts again from step 0", flush=True)
    return checkpoint


def _environments(config: dict[str, Any]) -> tuple[Any, Any]:
    """The batched training env (the run's seed, its training-seed permutation) and the validation env."""
    from train.envs import make_eval_env, make_train_env

    residual = ResidualConfig.from_dict(config["residual"])
    reward = RewardShaping.from_dict(config.get("reward"))
    base, base_kwargs = config.get("base", "M4"), config.get("base_kwargs", {})
    conditions = config.get("conditions")
    train_env = make_train_env(int(config["n_envs"]), residual, reward=reward, scenario=config["scenario"],
                               conditions=conditions, train_duration=config["train_duration"], base=base,
                               base_kwargs=base_kwargs, seed=int(config["seed"]))
    ev = config["eval"]
    eval_env = (make_eval_env(ev["n_episodes"], residual, reward=reward, scenario=config["scenario"],
                              conditions=conditions, base=base, base_kwargs=base_kwargs,
                              duration=config["eval_duration"])
                if ev["eval_freq"] > 0 else None)
    return train_env, eval_env


def _model(config: dict[str, Any], train_env: Any, checkpoint: Any) -> Any:
    """A new model, or the checkpoint's (policy, optimiser, step count, replay buffer, training-seed schedule)."""
    from train.algos import ALGORITHMS, build_model

    if checkpoint is None:
        model = build_model(config["algo"], train_env, config["hyperparameters"], seed=int(config["seed"]),
                            start_action=config.get("start_action"))
        if config.get("init_from"):
            init_policy_from(model, config["init_from"]["model"])
        return model
    model = ALGORITHMS[config["algo"]].load(checkpoint.model, env=train_env, device="cpu")
    if checkpoint.replay_buffer is not None:
        model.load_replay_buffer(checkpoint.replay_buffer)
    if checkpoint.schedule is not None:
        train_env.venv.resume_schedule(checkpoint.schedule)
    if checkpoint.gap:
        print(f"resume: {checkpoint.gap}", flush=True)
    print(f"resuming {config['algo']} from {checkpoint.model} at {model.num_timesteps} steps", flush=True)
    return model


def _next_log_index(out: Path) -> int:
    """The first unused ``logs/run_<k>`` (a killed segment keeps its logs)."""
    used = [int(m.group(1)) for p in (out / "logs").glob("run_*") if (m := re.fullmatch(r"run_(\d+)", p.name))]
    return max(used, default=0) + 1


def _checkpoint_saver(out: Path, train_env: Any, wall_offset: float, t0: float) -> Any:
    """``save(model) -> Checkpoint``: a checkpoint with the training-seed schedule and the run's wall time."""
    from train.rundir import save_checkpoint

    def save(model: Any) -> Any:
        return save_checkpoint(model, out, schedule=train_env.venv.schedule_state(),
                               wall_time_s=wall_offset + time.time() - t0)

    return save


def _callbacks(config: dict[str, Any], out: Path, eval_env: Any, saver: Any, start_steps: int,
               verbose: int) -> list[Any]:
    from train.callbacks import EpisodeMetricsCallback, ResidualEvalCallback, RunCheckpointCallback

    n_envs = int(config["n_envs"])
    ev = config["eval"]
    callbacks: list[Any] = [EpisodeMetricsCallback()]
    if eval_env is not None:
        callbacks.append(ResidualEvalCallback(
            eval_env, n_eval_episodes=ev["n_episodes"], eval_every=max(ev["eval_freq"] // n_envs, 1) * n_envs,
            run_dir=out, deterministic=True, verbose=verbose, wall_time_offset=float(config["wall_time_s"])))
    if config["checkpoint_freq"] > 0:
        callbacks.append(RunCheckpointCallback(config["checkpoint_freq"], saver, start_steps))
    return callbacks


def _learn(model: Any, callbacks: list[Any], remaining: int, args: argparse.Namespace, run_index: int) -> int:
    """``model.learn`` for the remaining steps; returns the number of the signal that interrupted it (0: none)."""
    from stable_baselines3.common.callbacks import CallbackList

    caught = 0

    def _term(signum: int, frame: Any) -> None:
        nonlocal caught
        caught = signum
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, _term)
    try:
        if remaining > 0:
            model.learn(total_timesteps=remaining, callback=CallbackList(callbacks), reset_num_timesteps=False,
                        progress_bar=not args.no_progress, tb_log_name=f"run_{run_index}")
    except KeyboardInterrupt:
        caught = caught or signal.SIGINT
        print(f"interrupted ({signal.Signals(caught).name}): saving a checkpoint", flush=True)
    finally:
        signal.signal(signal.SIGTERM, old)
    return int(caught)


def _finish(model: Any, config: dict[str, Any], out: Path, saved: Any) -> None:
    """The final model (the last checkpoint's files), exported actors, learning curve, then ``COMPLETE.json``."""
    from train.algos import ALGORITHMS
    from train.export import export_actor
    from train.plot import plot_learning_curve
    from train.rundir import BEST_DIR, BEST_MODEL, EVAL_CSV, link_atomically, mark_complete, write_json

    link_atomically(saved.model, out / "model.zip")
    if saved.replay_buffer is not None:
        link_atomically(saved.replay_buffer, out / "replay_buffer.pkl")
    write_json(out / "config.json", config)
    residual, base, base_kwargs = config["residual"], config.get("base", "M4"), config.get("base_kwargs", {})
    provenance = {"training_command": config["segments"][-1]["command"],
                  "commands": [s["command"] for s in config["segments"]],
                  "seed": config["seed"], "steps": config["num_timesteps"], "wall_time_s": config["wall_time_s"],
                  "scenario": config["scenario"], "conditions": config.get("conditions"), "dt": config["dt"],
                  "train_duration": config["train_duration"],
                  "n_envs": config["n_envs"], "hyperparameters": config["hyperparameters"],
                  "versions": config["versions"]}
    export_actor(model, out / "policy_final", residual, base=base, base_kwargs=base_kwargs,
                 metadata={**provenance, "which": "final"})
    best = out / BEST_DIR / BEST_MODEL
    if best.exists():
        best_model = ALGORITHMS[config["algo"]].load(best, device="cpu")
        export_actor(best_model, out / "policy_best", residual, base=base, base_kwargs=base_kwargs,
                     metadata={**provenance, "which": "best", "steps_of_best": int(best_model.num_timesteps)})
    plot_learning_curve(out / EVAL_CSV, out / "learning_curve.png",
                        title=f"{config['algo'].upper()} "
                              f"{'from scratch' if base == NO_BASE else 'residual on ' + base}, "
                              f"{config['scenario']}, seed {config['seed']}")
    mark_complete(out, config)


def main(argv: list[str] | None = None) -> int:
    """One training run (``python -m train``; ``--sweep`` is dispatched by :mod:`train.__main__`). Exit status
    0 when the run is complete, ``128 + signal`` when a signal interrupted it (a checkpoint was saved)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    status = run_checked(parser, lambda: check_arguments(args))  # one line, exit status 2
    if status:
        return status
    config, _ = run(args, argv)
    return 128 + signal.Signals[config["interrupted"]].value if config.get("interrupted") else 0
