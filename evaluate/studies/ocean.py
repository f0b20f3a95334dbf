"""The ocean tiers' results for the docs: a table of every policy paired against M4, and one episode per tier.

    python -m evaluate ocean [--seeds 8] [--docs docs] [--diagnose [--diagnose-seeds 8]]

For each tier of :data:`rov_gym.TIERS` it runs M1-M4 and the shipped learned policies on the first ``--seeds``
of the tier's test seeds (identical episodes for every policy), and writes

* the table between the ``<!-- ocean-table:start -->`` / ``<!-- ocean-table:end -->`` markers of
  ``docs/ocean.md``: per policy the mean position and attitude RMSE over t >= t_ss and the per-episode paired
  relative difference against M4 (95 % CI, episodes where neither diverged), and the diverged episodes;
* ``docs/figures/ocean_<tier>.png``: one M4 episode (the first test seed) with the current and the wave
  velocity at the vehicle, the sensor samples against the truth and the estimate's error;
* with ``--diagnose``, the ``ocean-nav`` diagnosis table (:mod:`evaluate.studies.ocean_navigation`).
"""

from __future__ import annotations

import argparse
import re
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import rov_gym
from evaluate.engine.runner import RunSpec, run_group
from evaluate.studies.learned import compare, per_episode

POLICIES = ("M1", "M2", "M3", "M4", "M4+RL", "M4+residual", "PPO", "SAC")
BASE = "M4"
TABLE_START, TABLE_END = "<!-- ocean-table:start -->", "<!-- ocean-table:end -->"
COLUMNS = (("pos_ss", "position RMSE t ≥ t_ss (m)"), ("att_ss", "attitude RMSE t ≥ t_ss (rad)"))


def tier_results(tier: str, n_seeds: int, policies: Sequence[str]) -> dict[str, dict[str, np.ndarray]]:
    """Per-episode columns (see :func:`evaluate.studies.learned.per_episode`) of each policy on ``tier``."""
    seeds = rov_gym.get_scenario(tier).test_seeds[:n_seeds]
    specs = [RunSpec(tier, p, seeds=seeds, label=p) for p in policies]
    return {p: per_episode(r) for p, r in zip(policies, run_group(specs), strict=True)}


def _cell(rel: dict[str, float]) -> str:
    if not np.isfinite(rel["relative"]):
        return "–"
    return f"{100 * rel['relative']:+.1f} % [{100 * rel['low']:+.1f}, {100 * rel['high']:+.1f}]"


def table(results: dict[str, dict[str, dict[str, np.ndarray]]], n_seeds: int, seconds: float) -> str:
    """The Markdown table of every tier and policy."""
    lines = [f"Measured by `python -m evaluate ocean --seeds {n_seeds}` on the first {n_seeds} test seeds "
             f"of each tier ({seconds:.0f} s wall). Mean over the episodes that did not diverge; the relative "
             f"columns are the per-episode paired difference against {BASE} (95 % CI).", "",
             "| tier | policy | " + " | ".join(f"{name}" for _, name in COLUMNS) + " | "
             + " | ".join(f"vs {BASE}: {key}" for key, _ in COLUMNS) + " | diverged |",
             "|---|---|" + "---:|" * (2 * len(COLUMNS) + 1)]
    for tier, per_policy in results.items():
        base = per_policy[BASE]
        for policy, cols in per_policy.items():
            ok = ~cols["diverged"]
            means = [f"{np.mean(cols[key][ok]):.4f}" if ok.any() else "–" for key, _ in COLUMNS]
            rel = compare(base, cols) if policy != BASE else None
            rels = [_cell(rel[key]) if rel is not None else "(base)" for key, _ in COLUMNS]
            lines.append(f"| `{tier}` | {policy} | " + " | ".join(means) + " | " + " | ".join(rels)
                         + f" | {int(cols['diverged'].sum())}/{len(ok)} |")
    return "\n".join(lines)


def episode(tier: str, seed: int) -> dict[str, np.ndarray]:
    """One M4 episode of ``tier``: time, true state, observation and the ocean ``info`` arrays."""
    from agents import make_policy

    env = rov_gym.ROVTrackEnv(tier)
    policy = make_policy(BASE, env)
    obs, info = env.reset(seed=seed)
    keys = [k for k in ("current", "wave_velocity", "raw_eta", "raw_nu", "estimate_variance", "thruster_gain")
            if k in info]
    rec: dict[str, list] = {"t": [], "eta": [], "nu": [], "obs": [], **{k: [] for k in keys}}
    start = np.array([True])
    done = False
    while not done:
        action, _ = policy.predict(obs, episode_start=start)
        start = np.array([False])
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        rec["t"].append(info["t"])
        rec["eta"].append(info["eta"])
        rec["nu"].append(info["nu"])
        rec["obs"].append(obs[:12].copy())
        for k in keys:
            rec[k].append(np.asarray(info[k], dtype=float))
    return {k: np.asarray(v) for k, v in rec.items()}


def figure(tier: str, ep: dict[str, np.ndarray], path: Path) -> None:
    """The four panels of one episode (panels without their model say so)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = ep["t"]
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    ax = axes[0, 0]
    for j, name in enumerate("NED"):
        ax.plot(t, ep["current"][:, j], lw=1, label=f"current {name}")
    ax.set_ylabel("current at the vehicle (m/s)")
    ax.legend(fontsize=7)
    ax = axes[0, 1]
    if np.any(ep["wave_velocity"]):
        for j, name in enumerate("NED"):
            ax.plot(t, ep["wave_velocity"][:, j], lw=0.8, label=f"wave {name}")
        ax.plot(t, ep["eta"][:, 2], "k--", lw=0.8, label="depth z (m)")
        ax.legend(fontsize=7)
    else:
        ax.text(0.5, 0.5, "no waves in this tier", ha="center", transform=ax.transAxes)
    ax.set_ylabel("wave orbital velocity (m/s)")
    ax = axes[1, 0]
    if "raw_eta" in ep:
        ax.plot(t, ep["eta"][:, 0], "k", lw=1, label="x true")
        ax.plot(t, ep["raw_eta"][:, 0], "C1.", ms=1.5, label="x USBL (held)")
        ax.plot(t, ep["eta"][:, 1], "k", lw=1, alpha=0.5, label="y true")
        ax.plot(t, ep["raw_eta"][:, 1], "C2.", ms=1.5, label="y USBL (held)")
        ax.legend(fontsize=7)
    else:
        ax.text(0.5, 0.5, "true state + white noise observed\n(no sensor models in this tier)", ha="center",
                transform=ax.transAxes)
    ax.set_ylabel("position (m)")
    ax.set_xlabel("t (s)")
    ax = axes[1, 1]
    err = ep["obs"][:, :3] - ep["eta"][:, :3]
    for j, name in enumerate("xyz"):
        ax.plot(t, err[:, j], lw=0.8, label=f"{name} observed − true")
    if "estimate_variance" in ep:
        sd = np.sqrt(ep["estimate_variance"][:, 0])
        ax.fill_between(t, -3 * sd, 3 * sd, color="0.8", label="±3σ (x) of the estimate")
    ax.set_ylabel("observation error (m)")
    ax.set_xlabel("t (s)")
    ax.legend(fontsize=7)
    if "thruster_gain" in ep:
        onset = np.flatnonzero(np.any(ep["thruster_gain"] != 1.0, axis=1))
        for a in axes.flat:
            if onset.size:
                a.axvline(t[onset[0]], color="r", lw=0.8, ls=":")
    for a in axes.flat:
        a.grid(alpha=0.3)
    fig.suptitle(f"{tier}: one M4 episode (seed {rov_gym.get_scenario(tier).test_seeds[0]})"
                 + (", red: thruster fault onset" if "thruster_gain" in ep else ""))
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_table(doc: Path, text: str, start: str = TABLE_START, end: str = TABLE_END) -> None:
    """Replace the table of ``doc`` between the markers ``start`` and ``end``."""
    body = doc.read_text()
    pattern = re.compile(re.escape(start) + ".*?" + re.escape(end), re.S)
    if not pattern.search(body):
        raise SystemExit(f"{doc} has no {start} ... {end} markers")
    doc.write_text(pattern.sub(lambda _: f"{start}\n{text}\n{end}", body))


def diagnose(doc: Path, n_seeds: int) -> None:
    """Run the ``ocean-nav`` diagnosis cases and write their table into ``doc``."""
    from evaluate.studies import ocean_navigation as nav

    t0 = time.perf_counter()
    results = []
    for case in nav.CASES:
        results.append((case, nav.run_case(case, n_seeds)))
        print(f"diagnosis: {case.label}: {results[-1][1]}", flush=True)
    write_table(doc, nav.diagnosis_table(n_seeds, time.perf_counter() - t0, results), nav.TABLE_START,
                nav.TABLE_END)
    print(f"diagnosis table written into {doc}")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=8, help="test seeds per tier (default 8)")
    parser.add_argument("--docs", type=Path, default=Path("docs"), help="docs directory (ocean.md, figures/)")
    parser.add_argument("--policies", nargs="+", default=list(POLICIES))
    parser.add_argument("--no-table", action="store_true", help="figures only")
    parser.add_argument("--no-figures", action="store_true", help="no per-tier figures")
    parser.add_argument("--diagnose", action="store_true", help="also the ocean-nav diagnosis table")
    parser.add_argument("--diagnose-seeds", type=int, default=8, help="test seeds of the diagnosis (default 8)")
    args = parser.parse_args(argv)
    if args.seeds < 2:
        parser.error(f"--seeds must be >= 2 (paired CIs), got {args.seeds}")
    if BASE not in args.policies:
        parser.error(f"--policies must include the base {BASE}")
    if args.diagnose:
        if args.diagnose_seeds < 1:
            parser.error(f"--diagnose-seeds must be >= 1, got {args.diagnose_seeds}")
        diagnose(args.docs / "ocean.md", args.diagnose_seeds)
    for tier in (() if args.no_figures else rov_gym.TIERS):
        figure(tier, episode(tier, rov_gym.get_scenario(tier).test_seeds[0]), args.docs / "figures" /
               f"ocean_{tier.split('-', 1)[1]}.png")
        print(f"figure of {tier} written", flush=True)
    if not args.no_table:
        t0 = time.perf_counter()
        results = {tier: tier_results(tier, args.seeds, args.policies) for tier in rov_gym.TIERS}
        write_table(args.docs / "ocean.md", table(results, args.seeds, time.perf_counter() - t0))
        print(f"table written into {args.docs / 'ocean.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
