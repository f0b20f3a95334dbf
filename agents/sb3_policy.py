"""A saved Stable-Baselines3 model as a policy with SB3's ``predict``, with the statistics it was trained with.

:func:`find_sb3_files` recognises the layouts SB3 users produce and :meth:`SB3Policy.load` loads the model
(algorithm read from the archive), applies the observation statistics of a ``VecNormalize`` and checks the
model's spaces against the environment's.

Layouts
-------
* **A model file** ``<name>.zip``. Statistics: ``vecnormalize.pkl`` or ``vec_normalize.pkl`` beside it; for a
  checkpoint ``<prefix>_<N>_steps.zip`` of SB3's ``CheckpointCallback``, ``<prefix>_vecnormalize_<N>_steps.pkl``
  beside it; for a file in an rl_zoo3 run directory, that run's ``<env_id>/vecnormalize.pkl``.
* **An rl_zoo3 run directory** (``logs/<algo>/<env_id>_<n>/``, recognised by ``<env_id>/config.yml`` or
  ``<env_id>/args.yml``): ``<env_id>.zip`` (the model at the end of training), ``best_model.zip`` (the best
  of rl_zoo3's periodic evaluations), ``<env_id>/vecnormalize.pkl``. The directory means the **final** model
  ``<env_id>.zip``, as rl_zoo3's own ``enjoy`` does without ``--load-best``: rl_zoo3 rewrites
  ``vecnormalize.pkl`` at the end of training, so these statistics belong to the final model.
  ``which="best"`` picks ``best_model.zip`` (with the same, final, statistics, as ``enjoy --load-best`` does;
  the policy's warnings say so). The run's ``config.yml``/``args.yml`` give the environment kwargs it was
  trained with; differences from the evaluated scenario, and training-time wrappers the evaluation does not
  apply, become warnings.
* **Any other directory**: ``best_model.zip``, ``model.zip``, ``final_model.zip`` in that order, else its only
  ``.zip``; ``which="best"`` / ``which="final"`` pick ``best_model.zip`` / ``final_model.zip`` (or
  ``model.zip``).

``stats=<path>`` names a statistics file explicitly and ``stats="none"`` evaluates without one. What was
applied (model file, statistics file or that none was found, and where it was looked for) is in
:meth:`SB3Policy.get_params`.

This module imports Stable-Baselines3 (and PyYAML, for rl_zoo3's files) only inside the functions that need
them: importing it costs nothing.
"""

from __future__ import annotations

import inspect
import json
import pickle
import re
import zipfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.base import observation_batch
from rov_gym.wrappers import is_reward_only, replayed_observation

SB3_ALGORITHMS = ("SAC", "TD3", "PPO", "A2C", "DDPG")
#: sb3-contrib's algorithms with a stateless ``predict`` (loaded when sb3-contrib is installed).
CONTRIB_ALGORITHMS = ("TQC",)
#: Model files of a plain directory, in the order a directory means them.
SB3_MODEL_FILES = ("best_model.zip", "model.zip", "final_model.zip")
VECNORMALIZE_FILES = ("vecnormalize.pkl", "vec_normalize.pkl")
#: ``which`` values: the best evaluation checkpoint, or the model at the end of training.
WHICH = ("final", "best")
#: rl_zoo3 hyper-parameters that change the environment the model saw and that an evaluation does not replay.
ZOO_ENV_CHANGING_KEYS = ("env_wrapper", "vec_env_wrapper", "frame_stack")
#: Keyword arguments of ``ROVTrackEnv`` that are not scenario fields.
_ENV_NON_SCENARIO_KWARGS = ("render_mode", "trajectory")
_CHECKPOINT_RE = re.compile(r"^(?P<prefix>.*)_(?P<steps>\d+)_steps$")


@dataclass(frozen=True)
class SB3Files:
    """The files a model spec resolves to.

    Attributes:
        model: The model archive.
        statistics: The ``VecNormalize`` file applied, or ``None``.
        layout: ``"file"`` (a ``.zip`` given directly), ``"directory"`` or ``"rl_zoo3"`` (a run directory, or a
            model file inside one).
        which: ``"final"``/``"best"`` when a directory was resolved by that choice, else ``None``.
        searched: Where statistics were looked for (in order), when none was named with ``stats=``.
        zoo_params: rl_zoo3's ``<env_id>`` folder of the run (``config.yml``, ``args.yml``), or ``None``.
        statistics_source: ``"found"``, ``"given"`` (``stats=<path>``), ``"disabled"`` (``stats=none``) or
            ``"none found"``.
    """

    model: Path
    statistics: Path | None
    layout: str
    which: str | None = None
    searched: tuple[Path, ...] = ()
    zoo_params: Path | None = None
    statistics_source: str = "none found"

    @property
    def label(self) -> str:
        """A short name for tables: the run directory's name for generic model names (``<algo>/<run>`` for an
        rl_zoo3 run, whose directories are ``<log folder>/<algo>/<env_id>_<n>``), else the file's stem."""
        generic = self.model.name in SB3_MODEL_FILES or (
            self.zoo_params is not None and self.model.stem == self.zoo_params.name)
        if not generic:
            return self.model.stem
        run = self.model.parent
        if self.layout != "rl_zoo3":
            return run.name
        name = f"{run.parent.name}/{run.name}" if run.parent.name else run.name
        return f"{name}[best]" if self.model.name == "best_model.zip" else name


def zoo_params_dir(run_dir: Path) -> Path | None:
    """rl_zoo3's ``<env_id>`` folder inside ``run_dir`` (it holds ``config.yml`` or ``args.yml``), or ``None``."""
    if not run_dir.is_dir():
        return None
    cands = sorted(d for d in run_dir.iterdir()
                   if d.is_dir() and ((d / "config.yml").is_file() or (d / "args.yml").is_file()))
    if len(cands) > 1:  # several env folders: the one with a model of its name
        named = [d for d in cands if (run_dir / f"{d.name}.zip").is_file()]
        cands = named or cands
    return cands[0] if cands else None


def _check_which(which: str | None) -> None:
    if which is not None and which not in WHICH:
        raise ValueError(f"which must be one of {list(WHICH)}, got {which!r}")


def _model_in_directory(path: Path, which: str | None, zoo: Path | None) -> Path:
    zips = sorted(path.glob("*.zip"))
    listing = [z.name for z in zips]
    if zoo is not None:
        name = "best_model.zip" if which == "best" else f"{zoo.name}.zip"
        if not (path / name).is_file():
            raise ValueError(f"rl_zoo3 run directory {str(path)!r} has no {name} (it holds {listing}); "
                             + ("pick the final model with which=final" if which == "best"
                                else "pick rl_zoo3's best evaluation checkpoint with which=best"))
        return path / name
    if which == "best":
        names: Sequence[str] = ("best_model.zip",)
    elif which == "final":
        names = ("final_model.zip", "model.zip")
    else:
        names = SB3_MODEL_FILES
    for name in names:
        if (path / name).is_file():
            return path / name
    if which is None and len(zips) == 1:
        return zips[0]
    raise ValueError(f"directory {str(path)!r} holds {listing}; expected "
                     + (f"one of {list(names)} for which={which}" if which else
                        f"one of {list(SB3_MODEL_FILES)} or a single .zip (which=best|final picks among them)"))


def find_sb3_model(path: str | Path, which: str | None = None) -> Path:
    """The model archive at ``path`` (a ``.zip``) or the one the directory ``path`` means (module docstring)."""
    return find_sb3_files(path, which=which, stats="none").model


def statistics_candidates(model: Path, zoo: Path | None = None) -> list[Path]:
    """Where the statistics of ``model`` may be, in the order they are looked for (module docstring)."""
    d = model.parent
    out = [d / name for name in VECNORMALIZE_FILES]
    m = _CHECKPOINT_RE.match(model.stem)
    if m:
        out.append(d / f"{m['prefix']}_vecnormalize_{m['steps']}_steps.pkl")
    zoo = zoo if zoo is not None else zoo_params_dir(d)
    if zoo is not None:
        out += [zoo / name for name in VECNORMALIZE_FILES]
    return out


def find_sb3_files(path: str | Path, which: str | None = None, stats: str | Path | None = None) -> SB3Files:
    """The model file and the statistics file a spec means (the layouts of the module docstring).

    Args:
        path: A ``.zip`` or a directory.
        which: ``"final"`` or ``"best"`` for a directory (default: the layout's documented choice).
        stats: A statistics file to apply, ``"none"`` for none, or ``None`` to look for one.

    Raises:
        ValueError: a missing file or directory, an ambiguous directory, a bad ``which``, a missing ``stats`` file.
    """
    _check_which(which)
    path = Path(path)
    if path.is_dir():
        zoo = zoo_params_dir(path)
        model = _model_in_directory(path, which, zoo)
        layout = "rl_zoo3" if zoo is not None else "directory"
        chosen = which or ("final" if zoo is not None else None)
    elif path.is_file():
        if which is not None:
            raise ValueError(f"which={which} applies to a directory; {str(path)!r} is a model file")
        model, chosen = path, None
        zoo = zoo_params_dir(path.parent)
        layout = "rl_zoo3" if zoo is not None else "file"
    else:
        raise ValueError(f"SB3 model {str(path)!r} not found (expected a .zip file or a directory holding one)")
    if stats is not None and str(stats).lower() == "none":
        return SB3Files(model, None, layout, chosen, (), zoo, "disabled")
    if stats is not None:
        given = Path(stats)
        if not given.is_file():
            raise ValueError(f"statistics file stats={str(stats)!r} not found")
        return SB3Files(model, given, layout, chosen, (), zoo, "given")
    searched = tuple(statistics_candidates(model, zoo))
    found = next((p for p in searched if p.is_file()), None)
    return SB3Files(model, found, layout, chosen, searched, zoo, "found" if found else "none found")


# --------------------------------------------------------------------------------------------------
# rl_zoo3's run files
# --------------------------------------------------------------------------------------------------
def read_zoo_yaml(path: Path) -> dict[str, Any]:
    """rl_zoo3's ``config.yml``/``args.yml`` (a YAML-dumped ``OrderedDict``) as a dict, without running code."""
    import yaml

    class _Loader(yaml.SafeLoader):
        pass

    def ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> dict[str, Any]:
        (pairs,) = loader.construct_sequence(node, deep=True)
        return {k: v for k, v in pairs}

    _Loader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", ordered_dict)
    _Loader.add_constructor("tag:yaml.org,2002:python/tuple",
                            lambda loader, node: tuple(loader.construct_sequence(node, deep=True)))
    data = yaml.load(path.read_text(), Loader=_Loader)  # noqa: S506 - a SafeLoader with two plain-data tags
    return dict(data) if isinstance(data, Mapping) else {}


@dataclass
class ZooRun:
    """What an rl_zoo3 run's ``config.yml`` and ``args.yml`` say about the environment the model saw."""

    env_id: str
    env_kwargs: dict[str, Any]
    eval_env_kwargs: dict[str, Any]
    normalize: Any = None
    env_changing: dict[str, Any] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    #: The run's observation-function wrappers (``rov_gym.wrappers.TrackingFeatures``), in order: ``(name, map)``
    #: with the batched map an evaluation replays (``rov_gym.wrappers.replayed_observation``).
    observation_wrappers: list[tuple[str, Any]] = field(default_factory=list)

    @classmethod
    def read(cls, params: Path) -> ZooRun:
        config: dict[str, Any] = {}
        args: dict[str, Any] = {}
        problems = []
        for name, target in (("config.yml", config), ("args.yml", args)):
            p = params / name
            if not p.is_file():
                continue
            try:
                target.update(read_zoo_yaml(p))
            except Exception as exc:  # noqa: BLE001 - the files are optional information
                problems.append(f"could not read {p}: {type(exc).__name__}: {exc}")
        # rl_zoo3 2.x: --env-kwargs replaces the file's env_kwargs; its evaluation env takes --eval-env-kwargs,
        # else the command line's --env-kwargs (env_kwargs given only in the hyper-parameter file do not reach it)
        env_kwargs = dict(args.get("env_kwargs") or config.get("env_kwargs") or {})
        eval_kwargs = dict(args.get("eval_env_kwargs") or args.get("env_kwargs") or {})
        changing = {k: config[k] for k in ZOO_ENV_CHANGING_KEYS if config.get(k) is not None}
        replayed: list[tuple[str, Any]] = []
        if "env_wrapper" in changing:
            kept = []
            for w in _wrapper_entries(changing["env_wrapper"]):
                name = _wrapper_name(w)
                if is_reward_only(name):
                    continue
                # an observation function replays only while no wrapper the evaluation cannot apply precedes it
                mapping = None if kept else replayed_observation(
                    name, dict(w[name] or {}) if isinstance(w, Mapping) else {})
                if mapping is not None:
                    replayed.append((name, mapping))
                else:
                    kept.append(w)
            if kept:
                changing["env_wrapper"] = kept
            else:
                del changing["env_wrapper"]
        return cls(str(args.get("env") or params.name), env_kwargs, eval_kwargs, config.get("normalize"), changing,
                   problems, replayed)


def _wrapper_entries(value: Any) -> list[Any]:
    """rl_zoo3's ``env_wrapper``: a name, a ``{name: kwargs}`` mapping, or a list of either."""
    return list(value) if isinstance(value, list) else [value]


def _wrapper_name(entry: Any) -> str:
    return str(next(iter(entry))) if isinstance(entry, Mapping) and entry else str(entry)


def _default_scenario_name() -> str:
    from rov_gym import ROVTrackEnv

    return str(inspect.signature(ROVTrackEnv).parameters["scenario"].default)


def _same_value(a: Any, b: Any) -> bool:
    """Equality of scenario values with numbers compared as numbers (``4`` equals ``4.0``) and tuples as lists."""
    number = (int, float, np.integer, np.floating)
    if isinstance(a, number) and isinstance(b, number) and not isinstance(a, bool) and not isinstance(b, bool):
        return float(a) == float(b) or (np.isnan(float(a)) and np.isnan(float(b)))
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        return a.keys() == b.keys() and all(_same_value(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same_value(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def scenario_differences(env_kwargs: Mapping[str, Any], evaluated: Any) -> list[str]:
    """``"field: trained <value>, evaluated <value>"`` for every scenario field in which the environment built
    from ``env_kwargs`` (``gym.make("ROVTrack-v0", **env_kwargs)``) differs from the ``evaluated`` scenario."""
    from rov_gym import get_scenario

    kwargs = {k: v for k, v in env_kwargs.items() if k not in _ENV_NON_SCENARIO_KWARGS}
    name = kwargs.pop("scenario", None) or _default_scenario_name()
    try:
        trained = get_scenario(name, **kwargs).as_dict()
    except (ValueError, TypeError) as exc:
        return [f"the training env kwargs {dict(env_kwargs)} do not build a ROVTrack scenario ({exc})"]
    here = evaluated.as_dict()
    out = []
    for key in trained:
        if key == "description":
            continue
        if not _same_value(trained[key], here.get(key)):
            out.append(f"{key}: trained {trained[key]!r}, evaluated {here.get(key)!r}")
    ignored = sorted(set(env_kwargs) & set(_ENV_NON_SCENARIO_KWARGS) - {"render_mode"})
    out += [f"{k}: trained with {env_kwargs[k]!r}, not replayed by this evaluation" for k in ignored]
    return out


# --------------------------------------------------------------------------------------------------
# spaces
# --------------------------------------------------------------------------------------------------
def env_spaces(env: Any) -> tuple[Any, Any]:
    """The single-environment observation and action spaces of a Gymnasium env, vector env or SB3 ``VecEnv``;
    ``ROVTrack-v0``'s when ``env`` is ``None``."""
    if env is None:
        from rov_gym.env import action_space, observation_space

        return observation_space(), action_space()
    obs = getattr(env, "single_observation_space", None)
    act = getattr(env, "single_action_space", None)
    return (env.observation_space if obs is None else obs), (env.action_space if act is None else act)


def check_spaces(model_obs: Any, model_act: Any, env_obs: Any, env_act: Any, what: str) -> None:
    """Raise ``ValueError`` naming both spaces when a model cannot run on the environment.

    The observation spaces must be of one type and shape (a dtype difference is cast away, as SB3 does); the
    action spaces of one type, shape and bounds (other bounds would give the actions another meaning).
    """
    def same_kind(a: Any, b: Any) -> bool:
        return type(a) is type(b) and getattr(a, "shape", None) == getattr(b, "shape", None)

    problems = []
    if not same_kind(model_obs, env_obs):
        problems.append(f"observation space {model_obs} does not match the environment's {env_obs}")
    bounds_differ = hasattr(model_act, "low") and hasattr(env_act, "low") and same_kind(model_act, env_act) and not (
        np.allclose(model_act.low, env_act.low) and np.allclose(model_act.high, env_act.high))
    if not same_kind(model_act, env_act) or bounds_differ:
        problems.append(f"action space {model_act} does not match the environment's {env_act}")
    if problems:
        raise ValueError(f"{what}: " + "; ".join(problems)
                         + f" (model: observation {model_obs}, action {model_act}; environment: observation "
                           f"{env_obs}, action {env_act})")


# --------------------------------------------------------------------------------------------------
# the policy
# --------------------------------------------------------------------------------------------------
def sb3_algorithm_from_archive(path: Path) -> str | None:
    """The algorithm name read from the archive's ``data`` (the module of its policy class), else ``None``."""
    try:
        with zipfile.ZipFile(path) as zf:
            data = json.loads(zf.read("data").decode())
    except (KeyError, OSError, ValueError, zipfile.BadZipFile):
        return None
    module = str(data.get("policy_class", {}).get("__module__", ""))
    m = re.match(r"(?:stable_baselines3|sb3_contrib)\.(\w+)\.policies", module)
    return m.group(1).upper() if m else None


def load_sb3_model(model_path: Path) -> Any:
    """The SB3 algorithm saved in ``model_path`` (its own class first, then :data:`SB3_ALGORITHMS` and, where
    sb3-contrib is installed, :data:`CONTRIB_ALGORITHMS`), on the CPU."""
    try:
        import stable_baselines3 as sb3
    except ImportError as exc:
        raise RuntimeError("loading a saved model needs stable-baselines3 (pip install 'rovtrack[rl]')") from exc
    classes = {name: getattr(sb3, name) for name in SB3_ALGORITHMS}
    try:
        import sb3_contrib
    except ImportError:
        pass
    else:
        classes.update({name: getattr(sb3_contrib, name) for name in CONTRIB_ALGORITHMS})
    guess = sb3_algorithm_from_archive(model_path)
    order = ([guess] if guess in classes else []) + [a for a in classes if a != guess]
    errors = []
    for name in order:
        try:
            return classes[name].load(str(model_path), device="cpu")
        except Exception as exc:  # noqa: BLE001 - try the next algorithm
            errors.append(f"{name}: {type(exc).__name__}: {exc}")
    raise ValueError(f"could not load {str(model_path)!r} as any of {order}: " + "; ".join(errors))


def load_statistics(path: Path) -> Any:
    """An SB3 ``VecNormalize`` saved with ``VecNormalize.save`` (its statistics; no environment attached)."""
    try:
        import stable_baselines3  # noqa: F401 - the pickle refers to its classes
    except ImportError as exc:
        raise RuntimeError("loading normalisation statistics needs stable-baselines3 (pip install "
                           "'rovtrack[rl]')") from exc
    with path.open("rb") as f:
        normalizer = pickle.load(f)
    if not hasattr(normalizer, "normalize_obs"):
        raise ValueError(f"{str(path)!r} holds a {type(normalizer).__name__}, not SB3 VecNormalize statistics")
    return normalizer


class SB3Policy:
    """A loaded SB3 model behind the ``predict`` signature, always deterministic.

    Args:
        model: The SB3 algorithm (``SAC``, ``TD3``, ``PPO``, ...).
        obs_normalizer: Optional ``VecNormalize`` whose observation statistics are applied.
        path: Where the model was loaded from.
        files: What :func:`find_sb3_files` resolved (recorded by :meth:`get_params`).
        warnings: Reasons the results may not mean what they seem (for reports).
        observation_map: The batched map of the observation-function wrappers the model was trained behind
            (``rov_gym.wrappers.replayed_observation``), applied before the statistics.
    """

    def __init__(self, model: Any, obs_normalizer: Any = None, path: str | None = None, *,
                 files: SB3Files | None = None, warnings: Sequence[str] = (),
                 observation_map: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        self.model = model
        self.obs_normalizer = obs_normalizer
        self.observation_map = observation_map
        self.path = path
        self.files = files
        self.warnings = list(warnings)
        if obs_normalizer is not None:
            obs_normalizer.training = False

    @classmethod
    def load(cls, path: str | Path, env: Any = None, *, which: str | None = None,
             stats: str | Path | None = None) -> SB3Policy:
        """Load the model ``path`` means (module docstring) for ``env``.

        Raises:
            ValueError: missing files (see :func:`find_sb3_files`), or the model's or the statistics'
                spaces do not match ``env``'s (the message names both).
        """
        files = find_sb3_files(path, which=which, stats=stats)
        model = load_sb3_model(files.model)
        env_obs, env_act = env_spaces(env)
        zoo = ZooRun.read(files.zoo_params) if files.zoo_params is not None else None
        observation_map = _observation_map(zoo, files.zoo_params)
        if observation_map is not None:
            env_obs = observation_map.observation_space
        check_spaces(model.observation_space, model.action_space, env_obs, env_act, f"model {str(files.model)!r}")
        normalizer = load_statistics(files.statistics) if files.statistics is not None else None
        if normalizer is not None and normalizer.norm_obs:
            shape = np.shape(normalizer.obs_rms.mean)
            if shape != tuple(env_obs.shape):
                raise ValueError(f"statistics {str(files.statistics)!r} are for observations of shape {shape}; "
                                 f"the environment's observation space is {env_obs}")
        return cls(model, normalizer, str(files.model), files=files,
                   warnings=_warnings(files, zoo, getattr(env, "scenario", None)), observation_map=observation_map)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        observation_batch(observation)  # NaN, inf or |x| > 1e9 refused, named, as for every agent
        obs = np.asarray(observation)
        if self.observation_map is not None:
            obs = self.observation_map(obs.reshape(-1, obs.shape[-1])).reshape(*obs.shape[:-1], -1)
        if self.obs_normalizer is not None:
            obs = self.obs_normalizer.normalize_obs(obs)
        action, state = self.model.predict(obs, state=state, episode_start=episode_start, deterministic=True)
        return np.asarray(action, dtype=np.float32), state

    def statistics_text(self) -> str:
        """The statistics file applied, or why none is (one line, for reports)."""
        f = self.files
        if f is None:
            return "applied (given as an object)" if self.obs_normalizer is not None else "none"
        if f.statistics is not None:
            off = "" if self.obs_normalizer is None or self.obs_normalizer.norm_obs else \
                " (it has norm_obs=False: observations are passed unchanged)"
            return f"`{f.statistics}`{off}"
        if f.statistics_source == "disabled":
            return "none (stats=none)"
        return "none found (looked for " + ", ".join(f"`{p}`" for p in f.searched) + ")"

    def get_params(self) -> dict[str, Any]:
        """What identifies this policy in results: algorithm, model file, statistics file (or none), warnings."""
        f = self.files
        return {"algorithm": type(self.model).__name__, "path": self.path,
                "model_file": str(f.model) if f else self.path,
                "layout": f.layout if f else None, "which": f.which if f else None,
                "statistics_file": str(f.statistics) if f and f.statistics else None,
                "statistics": self.statistics_text(),
                "statistics_searched": [str(p) for p in f.searched] if f else [],
                "vecnormalize": self.obs_normalizer is not None,
                "observation_map": None if self.observation_map is None else repr(self.observation_map),
                "warnings": list(self.warnings)}


def _observation_map(zoo: ZooRun | None, params: Path | None) -> Any:
    """The batched map of an rl_zoo3 run's observation-function wrapper, else ``None``."""
    if zoo is None or not zoo.observation_wrappers:
        return None
    if len(zoo.observation_wrappers) > 1:
        raise ValueError(f"rl_zoo3 run {str(params)!r} stacks {len(zoo.observation_wrappers)} observation wrappers "
                         f"{[n for n, _ in zoo.observation_wrappers]}; one is supported")
    return zoo.observation_wrappers[0][1]


def _warnings(files: SB3Files, zoo: ZooRun | None, scenario: Any) -> list[str]:
    """Why results of this model may not mean what they seem (rl_zoo3 runs: what its config.yml/args.yml say)."""
    out: list[str] = []
    if zoo is not None:
        out += zoo.problems
        if files.statistics is None and zoo.normalize not in (None, False, "False", "false"):
            out.append(f"rl_zoo3 trained this model with normalize: {zoo.normalize}, but no statistics are applied "
                       "(" + ("stats=none" if files.statistics_source == "disabled" else "none found") +
                       "): the policy sees raw observations")
        if scenario is not None:
            diff = scenario_differences(zoo.env_kwargs, scenario)
            if diff:
                out.append(f"rl_zoo3 trained on env kwargs {zoo.env_kwargs or '{}'}, which differ from the evaluated "
                           "scenario: " + "; ".join(diff))
        for key, value in zoo.env_changing.items():
            out.append(f"rl_zoo3 trained with {key}: {value}, which this evaluation does not apply")
        checkpoint = files.model.name != f"{files.zoo_params.name}.zip"  # best_model.zip, rl_model_<N>_steps.zip
        stats = files.statistics
        if checkpoint and stats is not None and stats.parent == files.zoo_params and \
                stats.stat().st_mtime > files.model.stat().st_mtime + 1.0:
            out.append(f"rl_zoo3 rewrites vecnormalize.pkl at the end of training: {files.model.name} runs with the "
                       "final statistics, not those of its checkpoint (as rl_zoo3's enjoy --load-best does)")
        if files.model.name == "best_model.zip":
            if zoo.eval_env_kwargs != zoo.env_kwargs:
                out.append(f"rl_zoo3 chose best_model.zip on evaluation env kwargs {zoo.eval_env_kwargs or '{}'} "
                           f"(training: {zoo.env_kwargs or '{}'})")
    return out


def load_sb3(path: str | Path, env: Any = None, *, which: str | None = None, stats: str | Path | None = None
             ) -> SB3Policy:
    """:meth:`SB3Policy.load`."""
    return SB3Policy.load(path, env, which=which, stats=stats)
