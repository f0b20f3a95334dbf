"""Turn a policy *spec* into an object with the SB3 ``predict`` signature.

Every policy that :mod:`evaluate` runs is called as::

    action, state = policy.predict(observation, state=None, episode_start=None, deterministic=True)

with batched observations ``(n, 31)`` (layout :mod:`rov_gym.spaces`) and actions ``(n, 6)`` in
``[-1, 1]``. :func:`resolve_policy` accepts:

* a controller name of :mod:`agents` (``"M1"`` ... ``"M4"``), optionally with parameter overrides:
  ``"M4:gamma=2,tc=7"`` or ``{"name": "M4", "gamma": 2, "tc": 7}``; built by
  ``agents.make_policy(name, env, **overrides)``;
* a saved Stable-Baselines3 model: a ``.zip`` file, a directory holding one (``best_model.zip``,
  ``model.zip``, ``final_model.zip`` or a single ``*.zip``) or an rl_zoo3 run directory (its final
  ``<env_id>.zip``), optionally ``"<path>:which=best"`` (or ``which=final``) and ``":stats=<file>"`` /
  ``":stats=none"``; loaded by :class:`agents.sb3_policy.SB3Policy` (the layouts and where the
  ``VecNormalize`` statistics are found are documented there), with the spaces checked against the
  environment's; ``predict`` is always deterministic;
* ``"module:Class"`` (or ``"path/to/file.py:Class"``), optionally ``"module:Class:k=v,..."``: a user
  class with the ``predict`` signature, built as ``Class.from_env(env, **kw)`` if it has
  ``from_env``, else ``Class(env, **kw)`` if its constructor takes an argument, else ``Class(**kw)``.

Anything else raises ``ValueError`` listing the valid forms and names.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.base import Controller
from agents.classical import CONTROLLERS
from agents.registry import (  # noqa: F401 - parse_value, split_top_level: the spec syntax of every command line
    VARIANTS,
    format_overrides,
    make_policy,
    parse_overrides,
    parse_value,
    policy_names,
    split_top_level,
)
from agents.residual import SHIPPED, ResidualPolicy, shipped_path
from agents.sb3_policy import (  # noqa: F401 - re-exported: evaluate's SB3 names since the first release
    SB3_ALGORITHMS,
    SB3_MODEL_FILES,
    VECNORMALIZE_FILES,
    SB3Policy,
    find_sb3_model,
    load_sb3,
)

_MODULE_RE = re.compile(r"^[A-Za-z_][\w]*(\.[A-Za-z_][\w]*)*$")
_IDENT_RE = re.compile(r"^[A-Za-z_][\w]*$")


# --------------------------------------------------------------------------------------------------
# names and overrides (agents.registry)
# --------------------------------------------------------------------------------------------------
def _policy_forms() -> str:
    names = ", ".join(CONTROLLERS)
    learned = ", ".join(f"'{n}'" for n in SHIPPED)
    return (f"valid policies: the named controllers {names} (with overrides, e.g. 'M4:gamma=2,tc=7', "
            f"{', '.join(repr(v) for v in VARIANTS)}), "
            f"{learned} (the shipped learned policies; ':seed=<k>' for one training seed's, "
            "'M4+residual:path=<run dir or .json>' for another), "
            "a saved Stable-Baselines3 model (a .zip file, a directory holding one or an rl_zoo3 run directory; "
            "options '<path>:which=best', '<path>:stats=<file>|none'), "
            "or 'module:Class' / 'file.py:Class' for a class with predict(observation, state, episode_start, "
            "deterministic)")


# --------------------------------------------------------------------------------------------------
# the resolved policy
# --------------------------------------------------------------------------------------------------
@dataclass
class ResolvedPolicy:
    """A policy ready to run, with what identifies it in the results.

    It is itself a policy: :meth:`predict` forwards to the wrapped object (always deterministic).

    Attributes:
        policy: The object with ``predict``.
        label: Short name for tables (``"M4"``, ``"M4[gamma=2]"``, ``"my_ctrl:PD"``, the model's file name).
        kind: ``"named"``, ``"sb3"`` or ``"class"``.
        spec: The spec it was resolved from (JSON-friendly).
        overrides: Parameter overrides given in the spec.
        params: The policy's parameters as far as it exposes them (see :func:`describe_params`).
    """

    policy: Any
    label: str
    kind: str
    spec: Any
    overrides: dict[str, Any] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        return self.policy.predict(observation, state=state, episode_start=episode_start, deterministic=True)

    def describe(self) -> dict[str, Any]:
        """JSON-friendly description (label, kind, spec, overrides, params, class)."""
        cls = type(self.policy)
        out = {"label": self.label, "kind": self.kind, "spec": jsonable(self.spec),
               "overrides": jsonable(self.overrides), "params": jsonable(self.params),
               "class": f"{cls.__module__}.{cls.__qualname__}"}
        if isinstance(self.policy, Controller):  # analytical guarantees a controller states about itself
            out.update({k: jsonable(v) for k, v in self.policy.time_bounds().items()})
        return out


def jsonable(obj: Any) -> Any:
    """A JSON-serialisable copy: arrays to lists, dataclasses to dicts, other objects to ``repr``."""
    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    if isinstance(obj, float):
        return obj if np.isfinite(obj) else str(obj)
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, np.ndarray):
        return [jsonable(v) for v in obj.tolist()] if obj.ndim else jsonable(obj.item())
    if isinstance(obj, Path):
        return str(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set, frozenset)):
        return [jsonable(v) for v in obj]
    return repr(obj)


def describe_params(policy: Any) -> dict[str, Any]:
    """The parameters a policy exposes: ``get_params()`` or ``config()`` (called), or a ``params`` /
    ``config`` / ``parameters`` attribute (dict or dataclass), or the policy itself when it is a
    dataclass; else ``{}``."""
    for name in ("get_params", "config", "params", "parameters"):
        value = getattr(policy, name, None)
        if value is None:
            continue
        if callable(value):
            try:
                value = value()
            except TypeError:
                continue
        js = jsonable(value)
        return js if isinstance(js, dict) else {name: js}
    if dataclasses.is_dataclass(policy):
        return jsonable(policy)
    return {}


# --------------------------------------------------------------------------------------------------
# resolvers
# --------------------------------------------------------------------------------------------------
def resolve_policy(spec: str | Mapping[str, Any] | Path | Any, env: Any) -> ResolvedPolicy:
    """Build the policy described by ``spec`` for ``env`` (a ``ROVTrackEnv`` or ``ROVTrackVectorEnv``).

    ``spec`` may also be an object that already has ``predict`` (used as is).

    Raises:
        ValueError: for an unknown name or malformed spec; the message lists the valid forms and names.
    """
    if isinstance(spec, ResolvedPolicy):
        return spec
    if not isinstance(spec, (str, Path, Mapping)) and callable(getattr(spec, "predict", None)):
        cls = type(spec)
        return ResolvedPolicy(spec, cls.__name__, "object", f"{cls.__module__}:{cls.__qualname__}",
                              params=describe_params(spec))
    if isinstance(spec, Mapping):
        return _resolve_mapping(spec, env)
    text = str(spec).strip()
    if not text:
        raise ValueError(f"empty policy spec; {_policy_forms()}")
    model = split_model_spec(text)
    if model is not None:
        return _resolve_sb3(Path(model[0]), env, model[1], text)
    head, sep, tail = text.partition(":")
    names = list(CONTROLLERS)
    if head in SHIPPED:
        return _resolve_residual(parse_overrides(tail) if sep else {}, env, text, head)
    if head in names:
        return _resolve_named(head, parse_overrides(tail) if sep else {}, env, text)
    if head.upper() in names:
        raise ValueError(f"unknown policy {head!r} (names are case-sensitive; did you mean {head.upper()!r}?); "
                         f"{_policy_forms()}")
    if sep:
        cls_name, sep2, kw_text = tail.partition(":")
        if (_MODULE_RE.match(head) or head.endswith(".py")) and _IDENT_RE.match(cls_name.split(".")[0] or "-"):
            return _resolve_class(head, cls_name, parse_overrides(kw_text) if sep2 else {}, env, text)
    raise ValueError(f"unknown policy {text!r}; {_policy_forms()}")


def _resolve_mapping(spec: Mapping[str, Any], env: Any) -> ResolvedPolicy:
    spec = dict(spec)
    if "name" in spec:
        name = spec.pop("name")
        label = spec.pop("label", None)
        if str(name).endswith(".zip") or Path(str(name)).is_dir():
            return _relabel(_resolve_sb3(Path(str(name)), env, spec, {"name": name, **spec}), label)
        if ":" in str(name):
            module, _, cls_name = str(name).partition(":")
            return _relabel(_resolve_class(module, cls_name, spec, env, {"name": name, **spec}), label)
        if name in SHIPPED:
            return _relabel(_resolve_residual(spec, env, {"name": name, **spec}, name), label)
        if name not in CONTROLLERS:
            raise ValueError(f"unknown policy {name!r}; {_policy_forms()}")
        return _relabel(_resolve_named(name, spec, env, {"name": name, **spec}), label)
    if len(spec) == 1:
        ((name, overrides),) = spec.items()
        if isinstance(overrides, Mapping):
            return _resolve_mapping({"name": name, **overrides}, env)
    raise ValueError(f"a policy given as a dict needs a 'name' key (or the form {{'M4': {{...}}}}), got {spec}; "
                     f"{_policy_forms()}")


def _relabel(rp: ResolvedPolicy, label: str | None) -> ResolvedPolicy:
    if label:
        rp.label = str(label)
    return rp


def _label(name: str, overrides: Mapping[str, Any]) -> str:
    return f"{name}[{format_overrides(overrides)}]" if overrides else name


def _resolve_named(name: str, overrides: dict[str, Any], env: Any, spec: Any) -> ResolvedPolicy:
    policy = make_policy(name, env, **overrides)
    return ResolvedPolicy(policy, _label(name, overrides), "named", spec, dict(overrides), describe_params(policy))


def _import_module(module: str) -> Any:
    from rov_gym.references.user import import_module

    return import_module(module, "policy", _policy_forms())


def _resolve_class(module: str, cls_name: str, kwargs: dict[str, Any], env: Any, spec: Any) -> ResolvedPolicy:
    mod = _import_module(module)
    obj: Any = mod
    for part in cls_name.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"module {module!r} has no attribute {cls_name!r}; {_policy_forms()}")
        obj = getattr(obj, part)
    if callable(getattr(obj, "from_env", None)):
        policy = obj.from_env(env, **kwargs)
    elif inspect.isclass(obj):
        policy = obj(env, **kwargs) if _takes_positional(obj) else obj(**kwargs)
    else:  # never call an arbitrary function named on a command line (os:getcwd, shutil:rmtree...)
        raise ValueError(f"{module}:{cls_name} is a {type(obj).__name__}, not a policy class; {_policy_forms()}")
    if not callable(getattr(policy, "predict", None)):
        raise TypeError(f"{module}:{cls_name} built a {type(policy).__name__} without a predict() method")
    label = _label(f"{Path(module).stem if module.endswith('.py') else module.rsplit('.', 1)[-1]}:{cls_name}",
                   kwargs)
    return ResolvedPolicy(policy, label, "class", spec, dict(kwargs), describe_params(policy))


def _takes_positional(factory: Any) -> bool:
    """Whether ``factory(env)`` is a valid call (a required or optional positional parameter, or ``*args``)."""
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        return True
    for p in sig.parameters.values():
        if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD, p.VAR_POSITIONAL):
            return True
    return False


# --------------------------------------------------------------------------------------------------
# Stable-Baselines3 (the loader, the layouts and the checks live in agents.sb3_policy)
# --------------------------------------------------------------------------------------------------
#: Options of a saved-model spec: ``"<path>:which=best"``, ``"<path>:stats=<file>|none"``.
SB3_OPTIONS = ("which", "stats")


def split_model_spec(text: str) -> tuple[str, dict[str, Any]] | None:
    """``"runs/x:which=best" -> ("runs/x", {"which": "best"})`` when ``text`` names a saved model (a ``.zip`` or
    an existing file or directory), with or without options; else ``None``."""
    def is_model(p: str) -> bool:
        path = Path(p)
        return p.endswith(".zip") or (path.exists() and (path.is_dir() or path.suffix == ".zip"))

    if is_model(text):
        return text, {}
    head, sep, tail = text.rpartition(":")
    if sep and head and is_model(head) and "=" in tail:
        options = parse_overrides(tail)
        unknown = sorted(set(options) - set(SB3_OPTIONS))
        if unknown:
            raise ValueError(f"unknown option(s) {unknown} for the saved model {head!r}; valid options: "
                             f"{list(SB3_OPTIONS)} (e.g. '{head}:which=best')")
        return head, options
    return None


#: The shipped residual policy on top of M4 (a training directory of ``python -m train`` resolves to it).
RESIDUAL_NAME = "M4+residual"


def _is_residual_run(path: Path) -> bool:
    """A training directory of ``python -m train`` (its ``config.json`` has a ``residual`` section)."""
    cfg = path / "config.json" if path.is_dir() else None
    if cfg is None or not cfg.exists():
        return False
    try:
        import json

        return "residual" in json.loads(cfg.read_text())
    except (OSError, ValueError):
        return False


def _resolve_residual(kwargs: dict[str, Any], env: Any, spec: Any, name: str = RESIDUAL_NAME) -> ResolvedPolicy:
    """A shipped learned policy (``agents.registry``), labelled by its spec: ``"PPO"``, ``"PPO:seed=1"``,
    ``"PPO:path=runs/ppo/policy_best.json"``."""
    kwargs = dict(kwargs)
    path = kwargs.pop("path", None)
    seed = kwargs.pop("seed", None)
    given = {**({"seed": int(seed)} if seed is not None else {}), **({"path": str(path)} if path is not None else {}),
             **kwargs}
    if path is None:
        path = shipped_path(name, None if seed is None else int(seed))
    policy = ResidualPolicy.load(path, env, **kwargs)
    label = f"{name}:{','.join(f'{k}={v}' for k, v in given.items())}" if given else name
    return ResolvedPolicy(policy, label, "residual", spec, {"path": str(path), **kwargs}, describe_params(policy))


def _resolve_sb3(path: Path, env: Any, options: Mapping[str, Any] | None = None, spec: Any = None
                 ) -> ResolvedPolicy:
    options = dict(options or {})
    unknown = sorted(set(options) - set(SB3_OPTIONS))
    if unknown:
        raise ValueError(f"unknown option(s) {unknown} for the saved model {str(path)!r}; valid options: "
                         f"{list(SB3_OPTIONS)}")
    if _is_residual_run(path):
        if options:
            raise ValueError(f"{str(path)!r} is a residual training run: use 'M4+residual:path={path}' "
                             f"(options {sorted(options)} apply to plain SB3 models)")
        return _resolve_residual({"path": str(path)}, env, str(path))
    stats = None
    if "stats" in options:  # parse_value reads "none" as None
        stats = "none" if options["stats"] is None else str(options["stats"])
        options["stats"] = stats
    pol = SB3Policy.load(path, env, which=options.get("which"), stats=stats)
    label = pol.files.label + (f"[stats={Path(stats).name}]" if stats is not None else "")
    return ResolvedPolicy(pol, label, "sb3", str(path) if spec is None else spec, options, pol.get_params())
