"""Checks of user input at the package boundary (one place; rov_gym, agents and the command lines use them).

Every check raises a ``TypeError`` (wrong kind of value: a string, a complex number, a dict where a
number is expected, a list where a mapping is expected) or a ``ValueError`` (right kind, outside the
allowed range, wrong size, non-finite, unknown name). The message names the parameter, the value
given and what is allowed, e.g.::

    ValueError: reward.w_position must be finite and >= 0, got -1
    TypeError: dt must be a real number, got str '0.01'
    ValueError: unknown reward key(s) ['w_pos']; valid keys: ['divergence_penalty', 'w_attitude', ...]

The helpers are cheap enough for the per-step path (``real_array`` on a float ndarray is one dtype
test and one shape test).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

#: Longest episode (control steps) a scenario may ask for: the reference is tabulated per step
#: (144 bytes a step, 720 MB here) and the evaluation keeps full-rate records of every step (194 bytes
#: a step, within its 1 GB budget), so a mistyped ``dt`` (1e-9) fails here rather than in a
#: multi-GiB allocation. 5e6 steps: 5,000 s at 1 ms, 50 s at 10 µs.
MAX_EPISODE_STEPS = 5_000_000

#: Largest allocation (bytes) a simulator or an evaluation run may ask for in one piece.
MAX_ALLOCATION_BYTES = 4 * 2**30

_REAL_KINDS = "fiu"


def describe(value: Any) -> str:
    """A short description of a value for an error message: numbers as they are, other things with their type."""
    if isinstance(value, np.ndarray):
        text = f"{value.dtype.name} array {np.array2string(value, threshold=12, separator=', ')}"
    elif isinstance(value, np.generic):
        text = f"{type(value.item()).__name__} {value.item()!r}" if value.dtype.kind not in _REAL_KINDS \
            else repr(value.item())
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        text = repr(value)
    else:
        text = f"{type(value).__name__} {value!r}"
    text = " ".join(text.split())  # arrays print on several lines
    return text if len(text) <= 200 else text[:197] + "..."


def real_number(value: Any, name: str, *, minimum: float | None = None, maximum: float | None = None,
                strict_minimum: bool = False, strict_maximum: bool = False, finite: bool = True) -> float:
    """``value`` as a Python ``float``, checked against ``[minimum, maximum]`` (open ends with ``strict_*``).

    Raises:
        TypeError: for anything but a real number (``str``, ``complex``, ``bool``, ``None``, containers).
        ValueError: for NaN/inf (when ``finite``) or a value outside the range, naming ``name`` and the range.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Real, np.integer, np.floating)):
        if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in _REAL_KINDS:
            value = value.item()
        else:
            raise TypeError(f"{name} must be a real number, got {describe(value)}")
    v = float(value)
    bad = math.isnan(v) or (finite and math.isinf(v))
    bad = bad or (minimum is not None and (v <= minimum if strict_minimum else v < minimum))
    bad = bad or (maximum is not None and (v >= maximum if strict_maximum else v > maximum))
    if bad:
        bounds = _range_text(minimum, maximum, strict_minimum, strict_maximum)
        raise ValueError(f"{name} must be {'finite' if finite else 'a number'}{' and' if bounds else ''}{bounds}, "
                         f"got {describe(value)}")
    return v


def _range_text(minimum: float | None, maximum: float | None, strict_min: bool, strict_max: bool) -> str:
    """`` >= 0``, `` in (0, 1)``... (empty without bounds)."""
    if minimum is not None and maximum is not None:
        return f" in {'(' if strict_min else '['}{minimum:g}, {maximum:g}{')' if strict_max else ']'}"
    if minimum is not None:
        return f" {'>' if strict_min else '>='} {minimum:g}"
    if maximum is not None:
        return f" {'<' if strict_max else '<='} {maximum:g}"
    return ""


def integer(value: Any, name: str, *, minimum: int | None = None, maximum: int | None = None) -> int:
    """``value`` as an ``int`` (an integral float such as ``2.0`` is accepted), within ``[minimum, maximum]``.

    Raises:
        TypeError: for a non-number (``str``, ``bool``, ``None``...).
        ValueError: for a non-integral or out-of-range value.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Real, np.integer, np.floating)):
        raise TypeError(f"{name} must be an integer, got {describe(value)}")
    if not (math.isfinite(float(value)) and float(value) == int(value)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    v = int(value)
    if (minimum is not None and v < minimum) or (maximum is not None and v > maximum):
        raise ValueError(f"{name} must be an integer{_range_text(minimum, maximum, False, False)}, got {value!r}")
    return v


def real_array(value: Any, name: str, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """``value`` as a float64 array of ``shape`` (any shape when ``None``); not checked for finiteness.

    A float or integer ndarray of the right shape passes with one dtype and one shape test (the
    per-step path); strings, complex numbers, dicts and ragged lists raise ``TypeError``.

    Raises:
        TypeError: for values that are not real numbers (named, with the offending type).
        ValueError: for a wrong shape (named, with the shape expected and the one given).
    """
    arr = value if isinstance(value, np.ndarray) else _as_array(value, name)
    if arr.dtype.kind not in _REAL_KINDS:
        if arr.dtype.kind == "b":
            raise TypeError(f"{name} must hold real numbers, got booleans: {describe(value)}")
        if arr.dtype.kind != "O":
            raise TypeError(f"{name} must hold real numbers, got {arr.dtype.name} values: {describe(value)}")
        arr = _object_to_float(arr, value, name)
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got shape {arr.shape}: {describe(value)}")
    return arr if arr.dtype == np.float64 else arr.astype(np.float64)


def _as_array(value: Any, name: str) -> np.ndarray:
    if isinstance(value, (str, bytes, Mapping, set)) or value is None:
        raise TypeError(f"{name} must hold real numbers, got {describe(value)}")
    try:
        return np.asarray(value)
    except (ValueError, TypeError) as exc:  # ragged nesting
        raise TypeError(f"{name} must be a number or a regular array of real numbers, got {describe(value)}") from exc


def _object_to_float(arr: np.ndarray, value: Any, name: str) -> np.ndarray:
    for item in arr.flat:
        if isinstance(item, (bool, np.bool_)) or not isinstance(item, (numbers.Real, np.integer, np.floating)):
            raise TypeError(f"{name} must hold real numbers, got an element {describe(item)} in {describe(value)}")
    return arr.astype(np.float64)


def finite_vector(value: Any, name: str, size: int, *, broadcast_scalar: bool = False,
                  minimum: float | None = None, strict_minimum: bool = False) -> np.ndarray:
    """``size`` finite real values (a scalar broadcast when ``broadcast_scalar``), optionally ``>= minimum``.

    Raises:
        TypeError: see :func:`real_array`.
        ValueError: see :func:`real_array`; also for a wrong count, NaN/inf or a value below ``minimum``,
            naming ``name``.
    """
    arr = real_array(value, name)
    if broadcast_scalar and arr.ndim == 0:
        arr = np.full(size, float(arr))
    if arr.shape != (size,):
        what = "a number or " if broadcast_scalar else ""
        raise ValueError(f"{name} must be {what}{size} values, got shape {arr.shape}: {describe(value)}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got {describe(value)}")
    if minimum is not None and not (np.all(arr > minimum) if strict_minimum else np.all(arr >= minimum)):
        raise ValueError(f"{name} must be {'>' if strict_minimum else '>='} {minimum:g} in every entry, "
                         f"got {describe(value)}")
    return arr


def mapping(value: Any, name: str, valid: Iterable[str]) -> dict[str, Any]:
    """``value`` as a ``dict`` whose keys are all in ``valid``.

    Raises:
        TypeError: when ``value`` is not a mapping (naming ``name`` and the type given).
        ValueError: for unknown keys, listing the valid ones.
    """
    valid = sorted(valid)
    if not isinstance(value, Mapping):
        raise TypeError(f"{name} must be a dict with keys from {valid}, got {describe(value)}")
    unknown = sorted(str(k) for k in value if k not in valid)
    if unknown:
        raise ValueError(f"unknown {name} key(s) {unknown}; valid keys: {valid}")
    return dict(value)


def dataclass_from(cls: type, value: Any, name: str, base: Any = None, allow_none: bool = False) -> Any:
    """An instance of the dataclass ``cls`` from an instance, a dict of its fields or (``allow_none``) ``None``.

    A dict changes the given fields of ``base`` when one is given, else of the class defaults.

    Raises:
        TypeError: when ``value`` is neither (naming ``name``, the class and the valid keys).
        ValueError: for unknown keys, listing the valid ones.
    """
    if isinstance(value, cls) or (allow_none and value is None):
        return value
    keys = sorted(f.name for f in dataclasses.fields(cls))
    if not isinstance(value, Mapping):
        kinds = f"a {cls.__name__}, None" if allow_none else f"a {cls.__name__}"
        raise TypeError(f"{name} must be {kinds} or a dict with keys from {keys}, got {describe(value)}")
    changes = mapping(value, name, keys)
    return dataclasses.replace(base, **changes) if base is not None else cls(**changes)


def check_size(name: str, count: float, limit: float, what: str, hint: str = "") -> None:
    """Refuse a derived size (``count``) above ``limit`` before anything of that size is allocated.

    Raises:
        ValueError: ``"<name> gives <count> <what>, above the limit of <limit>; <hint>"``.
    """
    if not count <= limit:
        raise ValueError(f"{name} gives {count:.4g} {what}, above the limit of {limit:.4g}"
                         + (f"; {hint}" if hint else ""))


def seed(value: Any, name: str = "seed") -> int | None:
    """A reset seed: ``None`` or an integer ``>= 0`` (what ``numpy.random.default_rng`` accepts)."""
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Integral, np.integer)):
        raise TypeError(f"{name} must be None or an integer >= 0, got {describe(value)}")
    if value < 0:
        raise ValueError(f"{name} must be None or an integer >= 0, got {value!r}")
    return int(value)


def option_dict(options: Any, valid: Iterable[str], name: str = "options") -> dict[str, Any]:
    """``reset(options=...)``: ``None`` (no options) or a dict with keys from ``valid``."""
    return {} if options is None else mapping(options, name, valid)
