"""A user's reference named by a string, so that it travels as scenario data (worker processes, Ray, config.json).

``trajectory="my_pkg.refs:Spiral"`` (or ``"path/to/refs.py:Spiral"``) in a scenario, ``--tasks my_pkg.refs:Spiral``
in ``python -m evaluate benchmark``: the object is imported and, if it is a class, instantiated with the
scenario's ``trajectory_kwargs``. It may be a time-only trajectory (``evaluate(t)``), a pose callable, or a
:class:`~rov_gym.references.ReferenceFamily` (parameters drawn per episode).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import sys
from collections.abc import Mapping
from pathlib import Path
from types import ModuleType
from typing import Any

FORMS = "a reference is named 'module:Name' or 'path/to/file.py:Name'"


def is_import_name(name: str) -> bool:
    """Whether a scenario's ``trajectory`` names an object to import (``module:Name``)."""
    return ":" in name


def import_module(module: str, what: str = "reference", hint: str = FORMS) -> ModuleType:
    """Import ``module`` (a dotted name, or a ``.py`` file path loaded once under a name derived from its path).

    Raises:
        ValueError: the file does not exist or the module cannot be imported (naming ``what`` and ``hint``).
    """
    if module.endswith(".py"):
        path = Path(module).resolve()
        if not path.is_file():
            raise ValueError(f"{what} module file {module!r} not found; {hint}")
        mod_name = f"_rovtrack_user_{path.stem}_{hashlib.sha1(str(path).encode()).hexdigest()[:8]}"
        if mod_name not in sys.modules:
            spec = importlib.util.spec_from_file_location(mod_name, path)
            mod = importlib.util.module_from_spec(spec)
            sys.modules[mod_name] = mod
            spec.loader.exec_module(mod)
        return sys.modules[mod_name]
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        raise ValueError(f"cannot import {what} module {module!r} ({exc}); {hint}") from exc


def load_reference(name: str, kwargs: Mapping[str, Any]) -> Any:
    """The object ``name`` (``module:Name``) names; a class is instantiated with ``kwargs``."""
    module, _, attr = name.rpartition(":")
    if not module or not attr:
        raise ValueError(f"bad reference name {name!r}; {FORMS}")
    obj: Any = import_module(module)
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"module {module!r} has no attribute {attr!r}; {FORMS}")
        obj = getattr(obj, part)
    if inspect.isclass(obj):
        return obj(**dict(kwargs))
    if kwargs:
        raise ValueError(f"trajectory_kwargs {dict(kwargs)} given for {name!r}, which is not a class")
    return obj
