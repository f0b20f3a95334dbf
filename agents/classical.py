"""The paper's four controllers by name: :data:`CONTROLLERS` and :func:`make_controller`.

The one registry of every policy name (these and the shipped learned policies) is :mod:`agents.registry`; this
module is its classical half, which the residual policy uses to build its base controller.
"""

from __future__ import annotations

from typing import Any

from agents.base import Controller
from agents.m4 import PredefinedTimeFuzzySMC
from agents.nftsmc import NonsingularFastTerminalSMC, PredefinedTimeNFTSMC
from agents.smc import SlidingModeController

#: The paper's methods by name: M1 SMC, M2 NFTSMC, M3 predefined-time NFTSMC, M4 the proposed PT-SMC + AFLS.
CONTROLLERS: dict[str, type[Controller]] = {
    "M1": SlidingModeController,
    "M2": NonsingularFastTerminalSMC,
    "M3": PredefinedTimeNFTSMC,
    "M4": PredefinedTimeFuzzySMC,
}


def make_controller(name: str, env: Any = None, **overrides: Any) -> Controller:
    """The controller ``name`` (a key of :data:`CONTROLLERS`, case-insensitive), configured from ``env`` when given
    (its ``vehicle``, ``dt``, ``tc`` and ``action_scale``); ``overrides`` are constructor arguments.

    Raises:
        ValueError: for an unknown name, listing the valid ones.
    """
    key = name.upper() if isinstance(name, str) else name
    if key not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; valid names: {sorted(CONTROLLERS)}")
    cls = CONTROLLERS[key]
    return cls.from_env(env, **overrides) if env is not None else cls(**overrides)
