"""Agents that drive ``ROVTrack-v0``: the paper's four sliding-mode controllers behind SB3's ``predict``.

``POLICIES`` maps the paper's names to the classes; :func:`make_policy` builds one, configured from
an environment when one is given::

    env = gym.make("ROVTrack-v0", scenario="paper-example-2")
    m4 = make_policy("M4", env)               # vehicle, dt, tc and action_scale from env.unwrapped
    action, _ = m4.predict(obs, episode_start=np.array([True]))
"""

from __future__ import annotations

from typing import Any

from agents.base import Controller, env_parameters, sig, switching_function
from agents.m4 import PredefinedTimeFuzzySMC
from agents.nftsmc import NonsingularFastTerminalSMC, PredefinedTimeNFTSMC, conservative_cv
from agents.nominal import NominalModel
from agents.predefined_time import ell, m4_bound, settling_time, settling_time_bound, validate_lemma1
from agents.smc import SlidingModeController

#: The paper's methods by name: M1 SMC, M2 NFTSMC, M3 predefined-time NFTSMC, M4 the proposed PT-SMC + AFLS.
POLICIES: dict[str, type[Controller]] = {
    "M1": SlidingModeController,
    "M2": NonsingularFastTerminalSMC,
    "M3": PredefinedTimeNFTSMC,
    "M4": PredefinedTimeFuzzySMC,
}


def make_policy(name: str, env: Any = None, **overrides: Any) -> Controller:
    """A controller by its paper name (``"M1"`` ... ``"M4"``, case-insensitive).

    Args:
        name: Key of :data:`POLICIES`.
        env: Optional environment (Gymnasium env, native vector env or SB3 ``VecEnv``) whose
            ``vehicle``, ``dt``, ``tc`` and ``action_scale`` configure the controller.
        **overrides: Constructor arguments (gains, options) taking precedence.

    Raises:
        ValueError: for an unknown name, listing the valid ones.
    """
    key = name.upper() if isinstance(name, str) else name
    if key not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; valid names: {sorted(POLICIES)}")
    cls = POLICIES[key]
    return cls.from_env(env, **overrides) if env is not None else cls(**overrides)


__all__ = [
    "POLICIES",
    "Controller",
    "NominalModel",
    "NonsingularFastTerminalSMC",
    "PredefinedTimeFuzzySMC",
    "PredefinedTimeNFTSMC",
    "SlidingModeController",
    "conservative_cv",
    "ell",
    "env_parameters",
    "m4_bound",
    "make_policy",
    "settling_time",
    "settling_time_bound",
    "sig",
    "switching_function",
    "validate_lemma1",
]
