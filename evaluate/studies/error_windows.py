"""Where in an episode a policy's tracking error lies: position and attitude RMSE per time window.

    python -m evaluate.studies.error_windows M4 M4+RL PPO [--scenario suite-mixed] [--episodes 50]
        [--edges 5 6 7 8 10 20 40]

Runs each policy on the scenario's first ``--episodes`` *validation* seeds (a diagnosis for choosing a recipe,
never a reported figure) and prints a Markdown table: per window ``[edge_i, edge_{i+1})`` (the last one to the end
of the run) the RMS over every episode's samples in it of the position error norm (mm) and of the attitude
error norm (mrad). A window's figure pools samples, so a window that starts at ``Tc`` and runs to the end gives
the root of the mean over episodes of the per-episode mean square, not the mean of the per-episode RMSEs.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import numpy as np

from evaluate.cli_common import integer_type, real_type, scenario_type
from evaluate.metrics.tracking import in_window

DEFAULT_EDGES = (5.0, 6.0, 7.0, 8.0, 10.0, 20.0, 40.0)


def error_by_window(policy: str, scenario: str, seeds: Sequence[int], edges: Sequence[float]
                    ) -> dict[str, np.ndarray]:
    """Position (m) and attitude (rad) RMS per window ``[edges[i], edges[i+1])``, the last to the run's end:
    ``{"position": (len(edges),), "attitude": (len(edges),)}``, pooled over the episodes' samples."""
    from evaluate.engine.runner import RunSpec, run

    if len(edges) == 0 or np.any(np.diff(edges) <= 0):
        raise ValueError(f"edges must be a non-empty increasing list of times (s), got {list(edges)}")
    result = run(RunSpec(scenario=scenario, policy=policy, seeds=list(seeds), decimate=1))
    t, error = result.series["t"], result.series["error"]
    position = np.sum(error[..., :3] ** 2, axis=-1)
    attitude = np.sum(error[..., 3:] ** 2, axis=-1)
    bounds = [*edges, np.inf]
    out = {"position": np.empty(len(edges)), "attitude": np.empty(len(edges))}
    for i, (start, end) in enumerate(zip(bounds[:-1], bounds[1:], strict=True)):
        inside = in_window(t, start) & ~in_window(t, end)  # the runner's "t >= start" windows, differenced
        out["position"][i] = np.sqrt(np.mean(position[:, inside])) if inside.any() else np.nan
        out["attitude"][i] = np.sqrt(np.mean(attitude[:, inside])) if inside.any() else np.nan
    return out


def window_table(rows: dict[str, dict[str, np.ndarray]], edges: Sequence[float]) -> str:
    """The Markdown table of :func:`error_by_window`'s results, one row per policy: attitude (mrad) / position (mm)."""
    heads = [f"{a:g}–{b:g} s" for a, b in zip(edges[:-1], edges[1:], strict=True)] + [f"≥ {edges[-1]:g} s"]
    lines = ["| policy | " + " | ".join(heads) + " |", "|---|" + "---:|" * len(heads)]
    for name, r in rows.items():
        cells = [f"{1e3 * a:.1f} / {1e3 * p:.1f}" for a, p in zip(r["attitude"], r["position"], strict=True)]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m evaluate.studies.error_windows", description=__doc__.split("\n\n")[0])
    p.add_argument("policies", nargs="+", help="policy specs, as python -m evaluate run takes them")
    p.add_argument("--scenario", type=scenario_type, default="suite-mixed")
    p.add_argument("--episodes", type=integer_type(1), default=50, help="first N validation seeds (default 50)")
    p.add_argument("--edges", type=real_type(0.0), nargs="+", default=list(DEFAULT_EDGES),
                   help="window starts in s, increasing (default 5 6 7 8 10 20 40)")
    args = p.parse_args(argv)
    from rov_gym import get_scenario

    seeds = get_scenario(args.scenario).validation_seeds[: args.episodes]
    if not seeds:
        p.error(f"scenario {args.scenario!r} has no validation seeds")
    rows = {name: error_by_window(name, args.scenario, seeds, args.edges) for name in args.policies}
    print(f"RMS per window, attitude (mrad) / position (mm); {args.scenario}, first {len(seeds)} validation seeds")
    print(window_table(rows, args.edges))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
