"""One registry of the policies by name: the paper's controllers, their documented variants and every shipped
learned policy. :func:`make_policy`, ``python -m evaluate list`` and ``python -m evaluate run --policies`` read it.

* **Controllers** (:data:`agents.classical.CONTROLLERS`): ``M1`` ... ``M4``, with constructor overrides written
  ``"M4:gamma=2,tc=7"`` (:func:`parse_policy_spec`); :data:`VARIANTS` are the documented one-line variants.
* **Shipped learned policies** (:func:`agents.residual.shipped_policies`): every exported actor in
  ``agents/pretrained/`` under the ``name`` its metadata gives (``M4+residual``, ``PPO``, ``SAC``); a new shipped
  policy only adds its ``.json`` and ``.npz``. Options: ``:seed=<k>`` (one training seed's actor),
  ``:path=<run dir or .json>`` (another actor), ``:which=best|final`` (of a training directory).

::

    make_policy("M4", env)                    # vehicle, dt, tc and action_scale from env.unwrapped
    make_policy("M4:leakage=1", env)          # a variant
    make_policy("M4+residual", env, seed=1)   # a shipped learned policy, training seed 1's actor
"""

from __future__ import annotations

import ast
import re
from collections.abc import Mapping
from typing import Any

from agents.classical import CONTROLLERS, make_controller
from agents.residual import ResidualPolicy, shipped_path, shipped_policies

#: The documented one-line variants of the controllers (``python -m evaluate list`` shows them): M4 with a
#: leakage on its fuzzy weights, and M4 adapting only the rotational DOFs' fuzzy term.
VARIANTS: tuple[str, ...] = ("M4:leakage=1", "M4:gamma=(0,0,0,1.6,1.6,1.6)")
#: Options of a shipped learned policy (the rest are its base controller's overrides).
LEARNED_OPTIONS = ("seed", "path", "which")

_IDENT_RE = re.compile(r"^[A-Za-z_][\w]*$")


def split_top_level(text: str, sep: str = ",") -> list[str]:
    """Split on ``sep`` outside brackets and quotes: ``"a=(1,2),b=3" -> ["a=(1,2)", "b=3"]``."""
    parts, depth, quote, cur = [], 0, "", []
    for ch in text:
        if quote:
            cur.append(ch)
            if ch == quote:
                quote = ""
            continue
        if ch in "'\"":
            quote = ch
        elif ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth -= 1
        elif ch == sep and depth == 0:
            parts.append("".join(cur))
            cur = []
            continue
        cur.append(ch)
    parts.append("".join(cur))
    return [p.strip() for p in parts if p.strip()]


def parse_value(text: str) -> Any:
    """A Python literal (``2``, ``0.5``, ``(0.1, 0.05, 0)``, ``True``, ``'x'``), else the string itself."""
    text = text.strip()
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    if low in ("none", "null"):
        return None
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def parse_overrides(text: str | Mapping[str, Any] | None) -> dict[str, Any]:
    """``"gamma=2,tc=7"`` (or a mapping) -> ``{"gamma": 2, "tc": 7}``; values via :func:`parse_value`."""
    if text is None:
        return {}
    if isinstance(text, Mapping):
        return dict(text)
    out: dict[str, Any] = {}
    for item in split_top_level(text):
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq or not _IDENT_RE.match(key):
            raise ValueError(f"bad override {item!r}: expected key=value with a Python identifier as key")
        out[key] = parse_value(value)
    return out


def format_overrides(overrides: Mapping[str, Any]) -> str:
    """Inverse of :func:`parse_overrides` for simple values (``{"gamma": 2} -> "gamma=2"``)."""
    return ",".join(f"{k}={v!r}" if isinstance(v, str) else f"{k}={v}" for k, v in overrides.items())



def parse_policy_spec(spec: str) -> tuple[str, dict[str, Any]]:
    """``"M4:gamma=2,tc=7" -> ("M4", {"gamma": 2, "tc": 7})``; ``"M4" -> ("M4", {})``."""
    name, sep, tail = str(spec).strip().partition(":")
    return name, parse_overrides(tail) if sep else {}


def policy_names() -> list[str]:
    """Every registered name: the controllers, then the shipped learned policies."""
    return [*CONTROLLERS, *shipped_policies()]


def canonical_name(name: str) -> str | None:
    """The registered spelling of ``name`` (controllers case-insensitively, learned policies exactly), or ``None``."""
    if isinstance(name, str) and name.upper() in CONTROLLERS:
        return name.upper()
    return name if name in shipped_policies() else None


def make_policy(name: str, env: Any = None, **overrides: Any) -> Any:
    """The policy ``name`` (a registered name, optionally with ``":k=v,..."`` overrides), configured from ``env``.

    Args:
        name: ``"M1"`` ... ``"M4"`` (case-insensitive), a shipped learned policy (``"M4+residual"``, ``"PPO"``,
            ``"SAC"``, see :func:`policy_names`), each optionally with overrides (``"M4:leakage=1"``).
        env: Optional environment (Gymnasium env, native vector env or SB3 ``VecEnv``): a controller takes its
            ``vehicle``, ``dt``, ``tc`` and ``action_scale``; a learned policy's base controller likewise.
        **overrides: Constructor arguments (a controller) or :data:`LEARNED_OPTIONS` and base-controller
            arguments (a learned policy), taking precedence over those in ``name``.

    Returns:
        A :class:`~agents.base.Controller` or a :class:`~agents.residual.ResidualPolicy`.

    Raises:
        ValueError: for an unknown name, listing the valid ones.
    """
    head, given = parse_policy_spec(name) if isinstance(name, str) else (name, {})
    key = canonical_name(head)
    if key is None:
        raise ValueError(f"unknown policy {name!r}; valid names: {policy_names()} (variants, e.g. "
                         f"{', '.join(VARIANTS)})")
    options = {**given, **overrides}
    if key in CONTROLLERS:
        return make_controller(key, env, **options)
    path, seed = options.pop("path", None), options.pop("seed", None)
    which = options.pop("which", "final")
    if path is None:
        path = shipped_path(key, None if seed is None else int(seed))
    return ResidualPolicy.load(path, env, which=which, base_kwargs=options or None)
