"""Agents that drive ``ROVTrack-v0``: the paper's four sliding-mode controllers and the shipped learned policies,
behind SB3's ``predict``.

:mod:`agents.registry` names them all; :func:`make_policy` builds one, configured from an environment when one
is given::

    env = gym.make("ROVTrack-v0", scenario="paper-example-2")
    m4 = make_policy("M4", env)               # vehicle, dt, tc and action_scale from env.unwrapped
    action, _ = m4.predict(obs, episode_start=np.array([True]))
    residual = make_policy("M4+residual", env)  # a shipped learned policy (python -m evaluate list)
"""

from __future__ import annotations

from agents.base import Controller, PredefinedTimePolicy, env_parameters, sig, switching_function
from agents.classical import CONTROLLERS
from agents.m4 import PredefinedTimeFuzzySMC
from agents.nftsmc import NonsingularFastTerminalSMC, PredefinedTimeNFTSMC, conservative_cv
from agents.nominal import NominalModel
from agents.predefined_time import ell, m4_bound, settling_time, settling_time_bound, validate_lemma1
from agents.registry import VARIANTS, make_policy, policy_names
from agents.smc import SlidingModeController

#: The paper's controllers by name (:data:`agents.classical.CONTROLLERS`).
POLICIES = CONTROLLERS

__all__ = [
    "POLICIES",
    "VARIANTS",
    "Controller",
    "NominalModel",
    "NonsingularFastTerminalSMC",
    "PredefinedTimeFuzzySMC",
    "PredefinedTimeNFTSMC",
    "PredefinedTimePolicy",
    "SlidingModeController",
    "conservative_cv",
    "ell",
    "env_parameters",
    "m4_bound",
    "make_policy",
    "policy_names",
    "settling_time",
    "settling_time_bound",
    "sig",
    "switching_function",
    "validate_lemma1",
]
