"""Where M4's tracking error under the ``ocean-nav`` tier comes from: the estimate's error per component, in closed
loop, and what removing each part of it (or each filter feature, or sensor impairment) does.

    python -m evaluate ocean --diagnose [--diagnose-seeds 8]

writes the table between the ``<!-- ocean-nav-diagnosis:start -->`` / ``<!-- ocean-nav-diagnosis:end -->`` markers
of ``docs/ocean.md``. Every row runs M4 on the same first test seeds of ``ocean-nav`` (``ocean-waves``: the same
conditions observed as true state + white noise); a row either hands M4 the true value of one part of the
observation instead of the estimate (the filter still runs), or changes the filter or a sensor.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

import rov_gym
from rov_gym.ocean import OceanConditions
from rov_gym.spaces import OBS_SLICES

TIER = "ocean-nav"
TABLE_START, TABLE_END = "<!-- ocean-nav-diagnosis:start -->", "<!-- ocean-nav-diagnosis:end -->"
#: Parts of the observation's measured state a row can replace with the truth.
PARTS = {"position": slice(0, 3), "attitude": slice(3, 6), "velocity": slice(6, 9), "rates": slice(9, 12)}


@dataclass(frozen=True)
class Case:
    """One row: a label, the tier, parts of the observation taken from the truth, navigation changes."""

    label: str
    tier: str = TIER
    true_parts: tuple[str, ...] = ()
    estimator: dict[str, Any] = dataclasses.field(default_factory=dict)
    sensors: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)


CASES = (
    Case("`ocean-waves`: true state + white noise observed", tier="ocean-waves"),
    Case("`ocean-nav`: the shipped filter observed"),
    *(Case(f"… with the true {part}", true_parts=(part,)) for part in PARTS),
    Case("filter: constant-velocity prediction (no accelerometer), `accel_psd` 0.05",
         estimator={"accelerometer": False, "accel_psd": 0.05}),
    Case("filter: heading bias not estimated", estimator={"heading_bias": False}),
    Case("filter: neither (constant velocity, heading bias as white noise)",
         estimator={"accelerometer": False, "accel_psd": 0.05, "heading_bias": False}),
    Case("… and a DVL at 100 Hz, on time", estimator={"accelerometer": False, "accel_psd": 0.05,
                                                     "heading_bias": False}, sensors={"dvl": {"rate": 100.0,
                                                                                              "latency": 0.0}}),
    Case("sensors: no AHRS heading bias", sensors={"ahrs": {"bias": "none", "bias_std": 0.0}}),
    Case("sensors: no DVL dropouts", sensors={"dvl": {"dropout": "none"}}),
    Case("sensors: USBL without outliers or losses", sensors={"usbl": {"dropout": "none",
                                                                        "outlier_probability": 0.0}}),
)


def _conditions(case: Case) -> OceanConditions:
    base = rov_gym.TIERS[case.tier]
    if not case.estimator and not case.sensors:
        return base
    nav = base.navigation
    changes: dict[str, Any] = {name: dataclasses.replace(getattr(nav, name), **fields)
                               for name, fields in case.sensors.items()}
    if case.estimator:
        changes["estimator"] = dataclasses.replace(nav.estimator, **case.estimator)
    return dataclasses.replace(base, navigation=dataclasses.replace(nav, **changes))


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def run_case(case: Case, n_seeds: int, policy: str = "M4", duration: float | None = None) -> dict[str, float]:
    """Closed-loop episodes of ``policy`` (M4) under ``case`` on the first ``n_seeds`` test seeds of ``ocean-nav``
    (``duration``: the scenario's unless given): tracking and estimate errors over ``t >= t_ss`` (means over
    episodes of per-episode RMS), estimate consistency."""
    from agents import make_policy

    scenario = rov_gym.get_scenario(TIER)
    seeds = list(scenario.test_seeds[:n_seeds])
    extra = {} if duration is None else {"duration": duration}
    venv = rov_gym.ROVTrackVectorEnv(n_seeds, case.tier, autoreset_mode="disabled", conditions=_conditions(case),
                                     **extra)
    controller = make_policy(policy, venv)
    obs, info = venv.reset(seed=seeds)
    start = np.ones(n_seeds, dtype=bool)
    alive = np.ones(n_seeds, dtype=bool)
    rec: dict[str, list] = {"t": [], "alive": [], "track": [], "est": [], "var": [], "nu_err": []}
    eta_d = OBS_SLICES["eta_d"]
    while alive.any():
        seen = obs.copy()
        truth = np.concatenate([info["eta"], info["nu"]], axis=1)
        for part in case.true_parts:
            seen[:, PARTS[part]] = truth[:, PARTS[part]]
        action, _ = controller.predict(seen, episode_start=start)
        start[:] = False
        obs, _, terminated, truncated, info = venv.step(action)
        rec["t"].append(np.asarray(info["t"], dtype=float).copy())
        rec["alive"].append(alive.copy())
        track = info["eta"] - obs[:, eta_d]
        track[:, 3:] = _wrap(track[:, 3:])
        est = obs[:, :12] - np.concatenate([info["eta"], info["nu"]], axis=1)
        est[:, 3:6] = _wrap(est[:, 3:6])
        rec["track"].append(track)
        rec["est"].append(est)
        rec["var"].append(info["estimate_variance"].copy() if "estimate_variance" in info
                          else np.full((n_seeds, 12), np.nan))
        alive &= ~(terminated | truncated)
    t, live = np.array(rec["t"]), np.array(rec["alive"])
    window = (t >= scenario.t_ss) & live
    track, est, var = np.array(rec["track"]), np.array(rec["est"]), np.array(rec["var"])

    def episode_rms(x: np.ndarray) -> float:  # x: (steps, envs, k) -> mean over envs of the RMS of |x| in the window
        sq = np.sum(x**2, axis=-1)
        return float(np.mean([np.sqrt(np.mean(sq[window[:, e], e])) for e in range(n_seeds)]))

    horizontal = est[..., :2][window]
    sd = np.sqrt(var[..., :2][window])
    return {
        "pos_ss": episode_rms(track[..., :3]), "att_ss": episode_rms(track[..., 3:]),
        "est_pos_h": episode_rms(est[..., :2]), "est_heading": episode_rms(est[..., 5:6]),
        "est_vel": episode_rms(est[..., 6:9]),
        "max_pos_h": float(np.max(np.linalg.norm(est[..., :2], axis=-1)[live])),
        "inside_3sigma": float(np.mean(np.abs(horizontal) <= 3.0 * sd)),
        "nees": float(np.mean(horizontal**2 / sd**2)),
    }


def diagnosis_table(n_seeds: int, seconds: float, results: Sequence[tuple[Case, dict[str, float]]]) -> str:
    """The Markdown table of :func:`run_case` results."""
    lines = [f"Measured by `python -m evaluate ocean --diagnose --diagnose-seeds {n_seeds}`: M4 on the first {n_seeds} "
             f"test seeds of `ocean-nav`, closed loop ({seconds:.0f} s wall). Errors are means over the episodes of "
             "the RMS over t ≥ t_ss; *estimate* columns: observation − truth; ±3σ and e²/σ²: the horizontal "
             "position errors against the filter's own variance (99.7 % and 1 if consistent); max: the largest "
             "horizontal position error of the estimate over the whole episodes.", "",
             "| case | position RMSE (m) | attitude RMSE (rad) | estimate: horizontal position (m) | estimate: heading "
             "(rad) | estimate: velocity (m/s) | max horizontal error (m) | inside ±3σ | e²/σ² |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for case, r in results:
        consistency = ("–", "–") if not np.isfinite(r["nees"]) else (f"{100 * r['inside_3sigma']:.1f} %",
                                                                     f"{r['nees']:.2f}")
        lines.append(f"| {case.label} | {r['pos_ss']:.4f} | {r['att_ss']:.4f} | {r['est_pos_h']:.4f} | "
                     f"{r['est_heading']:.4f} | {r['est_vel']:.4f} | {r['max_pos_h']:.2f} | {consistency[0]} | "
                     f"{consistency[1]} |")
    return "\n".join(lines)
