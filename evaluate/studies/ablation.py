"""Why a residual on M4 does not learn: partial cancellation of M4's adaptive term, on validation seeds.

    python -m evaluate ablation [--episodes 50] [--alphas 0 0.25 0.5 0.75 0.9 1]

A fixed (not learned) residual on the position DOFs, ``r = alpha * no_fuzzy_delta / authority``
(:data:`agents.residual_features.BASE_STATE_NAMES`: how M4's command would change without its fuzzy term),
removes the fraction ``alpha`` of the adaptive term from M4's command, through the same
:class:`~agents.residual.ResidualPolicy` and hold rule (5 control steps) a trained residual runs. ``alpha = 0``
is M4, ``alpha = 1`` removes the term on x, y, z. Beside them: ``M4`` with no adaptation on x, y, z (a one-line
option, ``gamma = (0, 0, 0, 1.6, 1.6, 1.6)``) and ``M4:leakage=1``. Printed: the change of each mean metric
against M4 on the first ``--episodes`` validation seeds of ``field`` (design decisions are taken there, never
on the test seeds).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

import numpy as np

from agents import make_policy
from agents.residual import ResidualPolicy
from agents.residual_features import FEATURE_DIM, ResidualConfig
from evaluate.metrics.tracking import RunningTrackingMetrics
from rov_gym.scenarios import get_scenario
from rov_gym.vector_env import ROVTrackVectorEnv

AUTHORITY = (1.5, 1.5, 1.5, 0.0, 0.0, 0.0)
KEYS = ("pos_whole", "pos_tc", "pos_ss", "att_whole", "att_tc", "att_ss", "effort")


class PartialCancellation:
    """The fixed actor ``r = alpha * no_fuzzy_delta[x, y, z] / authority`` (features -> action of x, y, z)."""

    def __init__(self, alpha: float) -> None:
        self.alpha = float(alpha)

    def __call__(self, features: np.ndarray) -> np.ndarray:
        delta = np.asarray(features, dtype=float)[:, FEATURE_DIM:FEATURE_DIM + 3]
        return np.clip(self.alpha * delta / np.asarray(AUTHORITY[:3]), -1.0, 1.0)


def rollout(make: Callable[[Any], Any], seeds: list[int]) -> dict[str, np.ndarray]:
    """Per-episode position / attitude RMSE over the whole run, t >= Tc, t >= t_ss, and effort ``sum |tau|^2 dt``
    (:class:`evaluate.metrics.tracking.RunningTrackingMetrics` over the samples after each control step)."""
    env = ROVTrackVectorEnv(len(seeds), scenario="field", autoreset_mode="disabled")
    policy = make(env)
    obs, _ = env.reset(seed=seeds)
    sc = env.scenario
    n = len(seeds)
    stats = RunningTrackingMetrics(n, env.dt, {"tc": sc.tc, "ss": sc.t_ss})
    alive = np.ones(n, dtype=bool)
    start = np.ones(n, dtype=bool)
    for _ in range(env.n_steps):
        action, _ = policy.predict(obs, episode_start=start)
        start[:] = False
        obs, _, _, _, info = env.step(action)
        stats.add(alive, info["eta"], info["eta_d"], info["tau_request"], info["tau_applied"],
                  info["saturated"], info["t"])
    per = [stats.pop(i) for i in range(n)]
    out = {"effort": np.array([p["effort"] for p in per])}
    for name, suffix in (("whole", ""), ("tc", "_tc"), ("ss", "_ss")):
        out[f"pos_{name}"] = np.array([p["pos_rmse" + suffix] for p in per])
        out[f"att_{name}"] = np.array([p["att_rmse" + suffix] for p in per])
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m evaluate ablation", description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=50, help="first N validation seeds of field")
    p.add_argument("--alphas", type=float, nargs="+", default=[0.25, 0.5, 0.75, 0.9, 1.0])
    args = p.parse_args(argv)
    seeds = list(get_scenario("field").validation_seeds[:args.episodes])
    cfg = ResidualConfig(authority=AUTHORITY, hold=5, base_state=True)
    cases: dict[str, Callable[[Any], Any]] = {"M4": lambda env: make_policy("M4", env)}
    for a in args.alphas:
        cases[f"M4 + cancel {a:g}"] = lambda env, a=a: ResidualPolicy(make_policy("M4", env), PartialCancellation(a),
                                                                      cfg, dt=env.dt)
    cases["M4:gamma=(0,0,0,1.6,1.6,1.6)"] = lambda env: make_policy("M4", env, gamma=(0, 0, 0, 1.6, 1.6, 1.6))
    cases["M4:leakage=1"] = lambda env: make_policy("M4", env, leakage=1.0)
    res = {name: rollout(make, seeds) for name, make in cases.items()}
    base = res["M4"]
    print(f"field, validation seeds {seeds[0]}..{seeds[-1]}: change of the mean against M4")
    print("| policy | " + " | ".join(KEYS) + " |\n|---|" + "---:|" * len(KEYS))
    for name, r in res.items():
        print(f"| {name} | " + " | ".join(f"{100 * (r[k].mean() / base[k].mean() - 1):+.1f} %" for k in KEYS) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
