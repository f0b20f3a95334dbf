"""What the SB3 ``VecEnv`` adapters over one shared simulator have in common (no SB3 import here)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


class SharedSimulatorVecEnvMethods:
    """``env_method`` / ``env_is_wrapped`` / ``set_attr`` for ``VecEnv`` s whose environments are one simulator.

    The class using it sets ``num_envs`` and ``venv`` (the native vector env).
    """

    num_envs: int
    venv: Any

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        raise AttributeError(f"{type(self).__name__} environments share one simulator; "
                             f"cannot set {attr_name!r} per env")

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        method = getattr(self.venv, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def _get_indices(self, indices: Any) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices
