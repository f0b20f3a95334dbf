"""Tables, figures and ``report.md`` of the robustness study (:mod:`evaluate.studies.robustness`).

Statistics per controller (part A) or per (current speed, parameter error) cell (part B), over the episodes
that did not diverge: mean, sample std, worst (max) and the 90 % CVaR (mean of the worst ``ceil(10 %)`` episodes,
:func:`evaluate.metrics.tracking.summarize`) of the RMSE; the fractions converged / entered within Tc are over all
episodes (a diverged one counts as not converged).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from evaluate.engine.policies import jsonable
from evaluate.engine.provenance import provenance
from evaluate.engine.runner import RunResult, check_identical_episodes
from evaluate.metrics import tracking as m
from evaluate.output.tables import csv_text, markdown_table
from rov_gym.spaces import DOF_NAMES as DOF

#: Experiment names of the study's two parts (RunSpec.experiment).
EXP_FIELD = "robustness-field"
EXP_EX2 = "robustness-ex2"
#: Tolerance of "within Tc" (one sample of the metrics is exact to the control period).
TC_TOL = 1e-9


# --------------------------------------------------------------------------------------------------
# statistics
# --------------------------------------------------------------------------------------------------
def stats(values: np.ndarray) -> dict[str, Any]:
    """:func:`evaluate.metrics.tracking.summarize` of the finite entries of a 1-D array (NaN entries are diverged),
    as floats."""
    s = m.summarize(np.asarray(values, dtype=float).reshape(-1), omit_nonfinite=True)
    return {k: (int(v) if k == "n" else float(v)) for k, v in s.items()}


def _cat(results: Sequence[RunResult], key: str) -> np.ndarray:
    return np.concatenate([np.asarray(r.metrics[key], dtype=float) for r in results])


def _window(results: Sequence[RunResult], role: str) -> str:
    """The window label of ``role`` (``"whole"``, ``"tc"``, ``"ss"``) shared by the runs; a window that starts
    after the end of a (shortened) run falls back to the whole run."""
    labels = {r.window_roles.get(role) or r.window_roles["whole"] for r in results}
    if len(labels) != 1:
        raise ValueError(f"runs of one cell have different {role!r} windows: {labels}")
    return labels.pop()


def _role_key(results: Sequence[RunResult], base: str, role: str) -> str:
    return f"{base}[{_window(results, role)}]"


def cell_summary(results: Sequence[RunResult]) -> dict[str, Any]:
    """Every reported statistic of the episodes of ``results`` (runs of one controller or one cell)."""
    tc = {float(r.tc) for r in results}
    if len(tc) != 1:
        raise ValueError(f"runs of one cell have different Tc: {tc}")
    tc_v = tc.pop()
    diverged = _cat(results, "diverged").astype(bool)
    n = diverged.size
    settle = _cat(results, "settling_max")
    first = np.concatenate([np.max(np.asarray(r.metrics["first_entry"], dtype=float), axis=1) for r in results])
    out: dict[str, Any] = {"n_episodes": n, "diverged": int(diverged.sum()), "tc": tc_v,
                           "band": {"rel": results[0].spec.rel_band, "abs": results[0].spec.abs_band},
                           "randomization": results[0].scenario.get("randomization"),
                           "windows": {role: _window(results, role) for role in ("whole", "tc", "ss")}}
    for role in ("whole", "ss"):
        out[f"pos_rmse_{role}"] = stats(_cat(results, _role_key(results, "rmse_position", role)))
        out[f"att_rmse_{role}"] = stats(_cat(results, _role_key(results, "rmse_attitude", role)))
        per = np.concatenate([np.asarray(r.metrics[_role_key(results, "rmse", role)], dtype=float) for r in results])
        out[f"dof_rmse_{role}"] = {d: stats(per[:, j]) for j, d in enumerate(DOF)}
    with np.errstate(invalid="ignore"):
        conv = np.isfinite(settle) & (settle <= tc_v + TC_TOL) & ~diverged
        entered = np.isfinite(first) & (first <= tc_v + TC_TOL) & ~diverged
    settle_dof = np.concatenate([np.asarray(r.metrics["settling"], dtype=float) for r in results])
    with np.errstate(invalid="ignore"):
        conv_dof = np.isfinite(settle_dof) & (settle_dof <= tc_v + TC_TOL) & ~diverged[:, None]
    out["converged_within_tc_dof"] = {d: float(conv_dof[:, j].mean()) for j, d in enumerate(DOF)}
    out["settling_dof_median"] = {d: float(np.nanmedian(settle_dof[:, j])) if np.isfinite(settle_dof[:, j]).any()
                                  else math.nan for j, d in enumerate(DOF)}
    out["converged_within_tc"] = float(conv.mean())
    out["entered_within_tc"] = float(entered.mean())
    out["settling_max"] = stats(settle)
    out["settled_ever"] = float((np.isfinite(settle) & ~diverged).mean())
    out["saturated_fraction"] = stats(_cat(results, "saturated_fraction"))
    out["saturated_fraction_before_tc"] = stats(_cat(results, "saturated_fraction_before_tc"))
    out["effort"] = stats(_cat(results, "effort"))
    return out


def split_parts(results: Sequence[RunResult]) -> tuple[list[RunResult], list[RunResult]]:

    return ([r for r in results if r.spec.experiment == EXP_FIELD],
            [r for r in results if r.spec.experiment == EXP_EX2])


def field_summaries(results: Sequence[RunResult]) -> list[dict[str, Any]]:
    return [{"controller": r.label, **cell_summary([r])} for r in results]


def grid_summaries(results: Sequence[RunResult]) -> list[dict[str, Any]]:
    """One summary per (speed, param_error) cell (the directions pooled), sorted by eps then speed."""
    cells: dict[tuple[float, float], list[RunResult]] = {}
    for r in results:
        cells.setdefault((float(r.spec.tags["speed"]), float(r.spec.tags["param_error"])), []).append(r)
    out = []
    for (v, eps), rs in sorted(cells.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        dirs = sorted({r.spec.tags.get("direction_deg") for r in rs}, key=lambda d: -1 if d is None else d)
        out.append({"speed": v, "param_error": eps, "directions_deg": dirs, **cell_summary(rs)})
    return out


# --------------------------------------------------------------------------------------------------
# per-episode rows
# --------------------------------------------------------------------------------------------------
def episode_rows(results: Sequence[RunResult]) -> list[dict[str, Any]]:
    rows = []
    for r in results:
        met = r.metrics
        ss = _window([r], "ss")
        wh = _window([r], "whole")
        first = np.max(np.asarray(met["first_entry"], dtype=float), axis=1)
        for i, seed in enumerate(r.seeds):
            row = {"experiment": r.spec.experiment, "variant": r.spec.variant_name, "controller": r.label,
                   "seed": seed, "speed": r.spec.tags.get("speed"), "direction_deg": r.spec.tags.get("direction_deg"),
                   "param_error": r.spec.tags.get("param_error"), "fingerprint": r.fingerprints[i],
                   "diverged": bool(met["diverged"][i]),
                   "pos_rmse_whole": float(met[f"rmse_position[{wh}]"][i]),
                   "pos_rmse_ss": float(met[f"rmse_position[{ss}]"][i]),
                   "att_rmse_ss": float(met[f"rmse_attitude[{ss}]"][i])}
            for j, d in enumerate(DOF):
                row[f"rmse_ss_{d}"] = float(met[f"rmse[{ss}]"][i, j])
            row.update({"settling_max": float(met["settling_max"][i]), "first_entry_max": float(first[i]),
                        "saturated_fraction": float(met["saturated_fraction"][i]),
                        "effort": float(met["effort"][i]), "t_end": float(met["t_end"][i])})
            rows.append(row)
    return rows


# --------------------------------------------------------------------------------------------------
# tables
# --------------------------------------------------------------------------------------------------
def f3(x: Any) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    x = float(x)
    if x == 0:
        return "0"
    return f"{x:.3g}" if 1e-2 <= abs(x) < 1e3 else f"{x:.2e}"


def pct(x: Any) -> str:
    return "—" if x is None or not math.isfinite(float(x)) else f"{100 * float(x):.1f} %"


def _md(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    return markdown_table(header, rows) + "\n"


def _msd(s: Mapping[str, Any]) -> str:
    return f"{f3(s['mean'])} ± {f3(s['std'])}"


def summary_rows(summaries: Sequence[Mapping[str, Any]], first: Sequence[str]) -> list[dict[str, Any]]:
    """Flat rows (CSV/JSON-friendly) of summaries: ``first`` columns, then every statistic."""
    rows = []
    for s in summaries:
        row = {k: s[k] for k in first}
        row.update({"n_episodes": s["n_episodes"], "diverged": s["diverged"]})
        for role in ("whole", "ss"):
            for stat in ("mean", "std", "worst", "cvar90"):
                row[f"pos_rmse_{role}_{stat}"] = s[f"pos_rmse_{role}"][stat]
            for stat in ("mean", "cvar90"):
                row[f"att_rmse_{role}_{stat}"] = s[f"att_rmse_{role}"][stat]
        for d in DOF:
            for stat in ("mean", "std", "worst", "cvar90"):
                row[f"rmse_ss_{d}_{stat}"] = s["dof_rmse_ss"][d][stat]
        row.update({f"converged_within_tc_{d}": s["converged_within_tc_dof"][d] for d in DOF})
        row.update({"converged_within_tc": s["converged_within_tc"], "entered_within_tc": s["entered_within_tc"],
                    "settled_ever": s["settled_ever"], "settling_max_mean": s["settling_max"]["mean"],
                    "saturated_fraction_mean": s["saturated_fraction"]["mean"],
                    "saturated_fraction_worst": s["saturated_fraction"]["worst"],
                    "effort_mean": s["effort"]["mean"]})
        rows.append(row)
    return rows


def noise_note(summ: Sequence[Mapping[str, Any]]) -> str:
    """A warning when the band floor lies below the scenario's sensor noise (the runs measure from noisy data)."""
    rnd = (summ[0].get("randomization") or {}) if summ else {}
    pos, ang = float(rnd.get("noise_position") or 0.0), float(rnd.get("noise_angle") or 0.0)
    floor = float((summ[0].get("band") or {}).get("abs", 0.0))
    if pos <= 0 and ang <= 0:
        return ""
    return (f" The scenario's sensor noise (position σ {pos:g} m, angles σ {math.degrees(ang):g}°) is larger than the "
            f"band floor {floor:g}: the controllers act on noisy measurements, so an error that must stay within "
            f"{floor:g} m / rad to the end rarely does (widen it with --band-abs; the same band applies to every "
            "controller).")


def band_text(s: Mapping[str, Any]) -> str:
    b = s.get("band") or {}
    return f"rel {b.get('rel', '?')}, abs {b.get('abs', '?')} m or rad"


def window_text(s: Mapping[str, Any]) -> str:
    w = s["windows"]
    return f"whole run ({w['whole']}), steady state ({w['ss']})"


def field_markdown(summ: Sequence[Mapping[str, Any]]) -> str:
    if not summ:
        return ""
    s0 = summ[0]
    head = ["controller", "episodes (diverged)", "pos RMSE whole: mean ± std", "worst", "CVaR90",
            "pos RMSE ss: mean ± std", "worst", "CVaR90", "att RMSE whole / ss: mean (rad)", "effort (N²s)",
            "saturated"]
    rows = []
    for s in summ:
        a, b = s["pos_rmse_whole"], s["pos_rmse_ss"]
        rows.append([s["controller"], f"{s['n_episodes']} ({s['diverged']})", _msd(a), f3(a["worst"]),
                     f3(a["cvar90"]), _msd(b), f3(b["worst"]), f3(b["cvar90"]),
                     f"{f3(s['att_rmse_whole']['mean'])} / {f3(s['att_rmse_ss']['mean'])}", f3(s["effort"]["mean"]),
                     pct(s["saturated_fraction"]["mean"])])
    text = (f"Position RMSE (m), windows: {window_text(s0)}; Tc = {s0['tc']:g} s. Statistics over the non-diverged "
            "episodes; CVaR90 = mean of the worst 10 %; saturated = mean fraction of control periods with a "
            "saturated thruster.\n\n") + _md(head, rows)
    head3 = (["controller", "converged ≤ Tc (all DOFs)"] + [f"{d} ≤ Tc" for d in DOF]
             + ["entered ≤ Tc (all)", "slowest DOF's convergence time (s), mean over the episodes where all settled"])
    rows3 = [[s["controller"], pct(s["converged_within_tc"])] + [pct(s["converged_within_tc_dof"][d]) for d in DOF]
             + [pct(s["entered_within_tc"]), f3(s["settling_max"]["mean"])] for s in summ]
    text += ("\nConvergence within Tc: the error stays inside its band max(rel |e(0)|, abs) from a time <= Tc to the "
             f"end of the episode (band {band_text(s0)}); fractions over all episodes." + noise_note(summ) + "\n\n"
             ) + _md(head3, rows3)
    head2 = ["controller"] + [f"E_{d} mean / CVaR90" for d in DOF]
    rows2 = [[s["controller"]] + [f"{f3(s['dof_rmse_ss'][d]['mean'])} / {f3(s['dof_rmse_ss'][d]['cvar90'])}"
                                  for d in DOF] for s in summ]
    text += (f"\nPer-DOF RMSE in the steady-state window ({s0['windows']['ss']}; m for x, y, z, rad for the angles):"
             "\n\n") + _md(head2, rows2)
    return text


def _pivot(grid: Sequence[Mapping[str, Any]], value: Any, fmt: Any = f3) -> str:
    speeds = sorted({g["speed"] for g in grid})
    errs = sorted({g["param_error"] for g in grid})
    by = {(g["speed"], g["param_error"]): g for g in grid}
    head = ["eps \\ current (m/s)"] + [f"{v:g}" for v in speeds]
    rows = [[f"{100 * e:g} %"] + [fmt(value(by[(v, e)])) if (v, e) in by else "" for v in speeds] for e in errs]
    return _md(head, rows)


def grid_markdown(grid: Sequence[Mapping[str, Any]]) -> str:
    if not grid:
        return ""
    g0 = grid[0]
    n = sorted({g["n_episodes"] for g in grid})
    w = g0["windows"]
    parts = [f"Cells: {', '.join(str(k) for k in n)} episodes each; Tc = {g0['tc']:g} s. "
             f"Diverged episodes in the whole grid: {sum(g['diverged'] for g in grid)}. At eps = 0 the plant is not "
             "perturbed: a cell's episodes differ only by the current's direction (at v = 0 they are identical).\n"]
    parts.append(f"\n**Mean position RMSE (m), steady state ({w['ss']})**\n\n"
                 + _pivot(grid, lambda g: g["pos_rmse_ss"]["mean"]))
    parts.append(f"\n**CVaR90 of the position RMSE (m), steady state ({w['ss']})**\n\n"
                 + _pivot(grid, lambda g: g["pos_rmse_ss"]["cvar90"]))
    parts.append(f"\n**Worst position RMSE (m), steady state ({w['ss']})**\n\n"
                 + _pivot(grid, lambda g: g["pos_rmse_ss"]["worst"]))
    parts.append(f"\n**Mean ± std of the position RMSE (m), whole run ({w['whole']})**\n\n"
                 + _pivot(grid, lambda g: g["pos_rmse_whole"], _msd))
    parts.append("\n**Fraction of episodes converged within Tc (every DOF)**\n\n"
                 + _pivot(grid, lambda g: g["converged_within_tc"], pct))
    parts.append(f"\n**Fraction of episodes converged within Tc, per DOF** (band {band_text(g0)})\n\n"
                 + _md(["current (m/s)", "eps"] + [f"{d} ≤ Tc" for d in DOF]
                       + ["slowest DOF: mean time (s) where all settled"],
                       [[f"{g['speed']:g}", f"{100 * g['param_error']:g} %"]
                        + [pct(g["converged_within_tc_dof"][d]) for d in DOF] + [f3(g["settling_max"]["mean"])]
                        for g in grid]))
    parts.append("\n**Fraction of episodes that entered every DOF's band within Tc**\n\n"
                 + _pivot(grid, lambda g: g["entered_within_tc"], pct))
    parts.append("\n**Mean saturated fraction (control periods with a saturated thruster)**\n\n"
                 + _pivot(grid, lambda g: g["saturated_fraction"]["mean"], pct))
    parts.append("\n**CVaR90 of the per-DOF steady-state RMSE (m / rad), one row per cell**\n\n"
                 + _md(["current (m/s)", "eps"] + [f"E_{d}" for d in DOF],
                       [[f"{g['speed']:g}", f"{100 * g['param_error']:g} %"]
                        + [f3(g["dof_rmse_ss"][d]["cvar90"]) for d in DOF] for g in grid]))
    return "".join(parts)


# --------------------------------------------------------------------------------------------------
# figures
# --------------------------------------------------------------------------------------------------
def field_figure(results: Sequence[RunResult], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    def log_ticks(axis: Any) -> None:
        axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
        axis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
        axis.set_minor_formatter(NullFormatter())

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for ax, role, title in ((axes[0], "whole", "whole run"), (axes[1], "ss", "steady state")):
        for k, r in enumerate(results):
            v = np.asarray(r.metrics[_role_key([r], "rmse_position", role)], dtype=float)
            v = np.sort(v[np.isfinite(v)])
            if v.size == 0:
                continue
            ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", color=f"C{k}", label=r.label)
            s = stats(v)
            ax.axvline(s["cvar90"], color=f"C{k}", ls=":", lw=1)
        ax.set_xscale("log")
        log_ticks(ax.xaxis)
        ax.set_xlabel(f"position RMSE (m), {title} ({_window(results[:1], role)})")
        ax.set_ylabel("fraction of episodes ≤ x")
        ax.grid(alpha=0.3, which="both")
        ax.set_title(f"field, {results[0].n_episodes} episodes: ECDF (dotted: CVaR90)", fontsize=9)
    axes[0].legend(fontsize=8)
    ax = axes[2]
    data = []
    for r in results:
        v = np.asarray(r.metrics[_role_key([r], "rmse_position", "ss")], dtype=float)
        data.append(v[np.isfinite(v)])
    ax.boxplot(data, whis=(0, 100))
    ax.set_xticks(range(1, len(results) + 1), [r.label for r in results], fontsize=8)
    ax.set_yscale("log")
    log_ticks(ax.yaxis)
    ax.set_ylabel("position RMSE (m), steady state")
    ax.set_title("min / quartiles / max", fontsize=9)
    ax.grid(alpha=0.3, axis="y", which="both")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def grid_figure(grid: Sequence[Mapping[str, Any]], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    speeds = sorted({g["speed"] for g in grid})
    errs = sorted({g["param_error"] for g in grid})
    by = {(g["speed"], g["param_error"]): g for g in grid}
    w = grid[0]["windows"]
    panels = [
        (lambda g: g["pos_rmse_ss"]["mean"], f"mean position RMSE (m), {w['ss']}", True, "{:.3g}"),
        (lambda g: g["pos_rmse_ss"]["cvar90"], f"CVaR90 position RMSE (m), {w['ss']}", True, "{:.3g}"),
        (lambda g: float(np.mean(list(g["converged_within_tc_dof"].values()))),
         "fraction converged within Tc, mean over the 6 DOFs", False, "{:.0%}"),
        (lambda g: g["saturated_fraction"]["mean"], "mean saturated fraction", False, "{:.1%}"),
    ]
    import matplotlib.patheffects as pe

    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    for ax, (fn, title, log, fmt) in zip(axes.ravel(), panels, strict=True):
        z = np.full((len(errs), len(speeds)), np.nan)
        for i, e in enumerate(errs):
            for j, v in enumerate(speeds):
                if (v, e) in by:
                    z[i, j] = fn(by[(v, e)])
        finite = z[np.isfinite(z)]
        norm = LogNorm(vmin=finite[finite > 0].min(), vmax=finite.max()) if log and (finite > 0).any() else None
        im = ax.imshow(z, origin="lower", aspect="auto", cmap="viridis", norm=norm,
                       vmin=None if norm else (0.0 if not log else None), vmax=None if norm else (1.0 if not log
                                                                                                   else None))
        for i in range(len(errs)):
            for j in range(len(speeds)):
                if np.isfinite(z[i, j]):
                    ax.text(j, i, fmt.format(z[i, j]), ha="center", va="center", fontsize=8, color="w",
                            path_effects=[pe.withStroke(linewidth=2, foreground="k")])
        ax.set_xticks(range(len(speeds)), [f"{v:g}" for v in speeds])
        ax.set_yticks(range(len(errs)), [f"{100 * e:g}" for e in errs])
        ax.set_xlabel("current speed (m/s)")
        ax.set_ylabel("plant parameter error eps (%)")
        ax.set_title(title, fontsize=9)
        fig.colorbar(im, ax=ax, shrink=0.85)
    fig.suptitle(f"M4 on paper-example-2: {grid[0]['n_episodes']} episodes per cell "
                 f"(directions {grid[-1]['directions_deg']})", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------------------------------
# the results directory
# --------------------------------------------------------------------------------------------------
def _write_tables(out: Path, name: str, summaries: Any, rs: Sequence[RunResult], markdown: str,
                  keys: list[str]) -> None:
    """``tables/<name>.{md,csv,json}`` and ``episodes_<name>.csv`` of one part."""
    (out / "tables" / f"{name}.md").write_text(markdown)
    (out / "tables" / f"{name}.csv").write_text(csv_text(summary_rows(summaries, keys)))
    (out / "tables" / f"{name}.json").write_text(json.dumps(jsonable(summaries), indent=1))
    (out / f"episodes_{name.split('_')[0]}.csv").write_text(csv_text(episode_rows(rs)))


def _study_config(results: Sequence[RunResult], field_rs: Sequence[RunResult], ex2_rs: Sequence[RunResult],
                  cfg: Any, command: Sequence[str], wall_time: float, backend_stats: Mapping[str, Any],
                  identical: Mapping[str, Any]) -> dict[str, Any]:
    """``config.json``: provenance, the study's configuration, the backend's statistics, the runs."""
    busy = dict(backend_stats.get("task_seconds") or {})
    return {
        **provenance(command, packages=["ray"]),
        "study": cfg.as_dict(),
        "backend": dict(backend_stats),
        "wall_time_s": round(wall_time, 2),
        "task_time_s": {"field": round(float(busy.get(EXP_FIELD, 0.0)), 2),
                        "ex2": round(float(busy.get(EXP_EX2, 0.0)), 2)},
        "episodes": {"field": sum(r.n_episodes for r in field_rs), "ex2": sum(r.n_episodes for r in ex2_rs)},
        "control_steps": int(sum(r.steps for r in results)),
        "identical_episodes_field": identical,
        "scenarios": {**({"field": field_rs[0].scenario} if field_rs else {}),
                      **({"paper-example-2 (first cell; the cells differ by current_ned and randomization)":
                          ex2_rs[0].scenario} if ex2_rs else {})},
        "runs": [{"key": r.key, "policy": r.policy, "overrides": dict(r.spec.overrides), "seeds": r.seeds,
                  "tags": dict(r.spec.tags), "windows": r.windows, "window_roles": r.window_roles}
                 for r in results],
    }


def _report_header(config: Mapping[str, Any], wall_time: float, backend_stats: Mapping[str, Any]) -> list[str]:
    git = config["git"]
    rev = f"{git['commit'][:12]}{' (uncommitted changes)' if git.get('dirty') else ''}" if git else "unknown"
    v = config["versions"]
    busy = dict(backend_stats.get("task_seconds") or {})
    cpu = {"field": float(busy.get(EXP_FIELD, 0.0)), "ex2": float(busy.get(EXP_EX2, 0.0))}
    return ["# ROVTrack robustness study", "",
            f"Generated by `{config['command']}` on {config['created_utc']} — rovtrack {v.get('rovtrack')}, "
            f"git {rev}, Python {v.get('python')}, {config['machine']['cpus']} CPUs, backend "
            f"`{backend_stats.get('backend', '?')}`.",
            f"Wall time of the simulation: **{wall_time:.1f} s** for {config['episodes']['field']} + "
            f"{config['episodes']['ex2']} episodes ({config['control_steps']:,} control steps; "
            f"summed task time: field {cpu['field']:.0f} s, paper-example-2 {cpu['ex2']:.0f} s). Load average "
            f"(1, 5, 15 min) at the start {backend_stats.get('load_average_start')}, at the end "
            f"{backend_stats.get('load_average_end')} (the machine may be shared).", ""]


def _field_section(field_rs: Sequence[RunResult], field_s: Any, identical: Mapping[str, Any],
                   figure: Path | None, out: Path) -> list[str]:
    seeds = field_rs[0].seeds
    lines = ["## A. field: M1–M4 and M4 + residual over randomised episodes", "",
             f"Seeds {seeds[0]}..{seeds[-1]} ({len(seeds)} episodes, disjoint from field's train and eval "
             "seeds); every controller saw the same episodes: "
             + ("**yes**" if identical["all"] else f"**no** {identical['groups']}") + ".", "",
             field_markdown(field_s)]
    if figure is not None:
        lines += ["", f"![field RMSE distribution]({figure.relative_to(out)})", ""]
    return lines


def _ex2_section(ex2_rs: Sequence[RunResult], grid_s: Any, figure: Path | None, out: Path) -> list[str]:
    g0 = ex2_rs[0].spec
    lines = ["## B. M4 on paper-example-2: constant current × plant parameter error", "",
             "Plant damping (linear, quadratic), added mass and mass each scaled by 1 + u·eps, u ~ U(-1, 1) "
             "per coefficient and episode; the controller keeps its nominal model. Current constant, "
             f"directions {sorted({d for d in (r.spec.tags['direction_deg'] for r in ex2_rs) if d is not None})}"
             f" deg (v > 0); duration {ex2_rs[0].scenario['duration']:g} s, "
             f"dt {ex2_rs[0].scenario['dt']:g} s; controller {g0.policy_label()}.", "",
             grid_markdown(grid_s)]
    if figure is not None:
        lines += ["", f"![M4 heatmaps]({figure.relative_to(out)})", ""]
    return lines


def write_study(results: Sequence[RunResult], cfg: Any, out: Path, *, command: Sequence[str], wall_time: float,
                backend_stats: Mapping[str, Any] | None = None, figures: bool = True) -> dict[str, Path]:
    """Write the study's results directory into ``out``: an empty directory, the temporary one of
    :func:`evaluate.cli_common.results_directory`, which moves it into place when complete."""
    import time

    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "tables").mkdir()
    backend_stats = dict(backend_stats or {})
    field_rs, ex2_rs = split_parts(results)
    field_s = field_summaries(field_rs)
    grid_s = grid_summaries(ex2_rs)
    figs: dict[str, Path] = {}
    if field_rs:
        _write_tables(out, "field", field_s, field_rs, field_markdown(field_s), ["controller"])
        if figures:
            figs["field"] = field_figure(field_rs, out / "figures" / "field_rmse_distribution.png")
    if ex2_rs:
        _write_tables(out, "ex2_grid", grid_s, ex2_rs, grid_markdown(grid_s), ["speed", "param_error"])
        if figures:
            figs["ex2"] = grid_figure(grid_s, out / "figures" / "ex2_heatmaps.png")
    identical = check_identical_episodes(field_rs) if field_rs else {"all": True, "groups": {}}
    config = _study_config(results, field_rs, ex2_rs, cfg, command, wall_time, backend_stats, identical)
    lines = _report_header(config, wall_time, backend_stats)
    if field_rs:
        lines += _field_section(field_rs, field_s, identical, figs.get("field"), out)
    if ex2_rs:
        lines += _ex2_section(ex2_rs, grid_s, figs.get("ex2"), out)
    (out / "report.md").write_text("\n".join(lines) + "\n")
    config["wall_time_outputs_s"] = round(time.perf_counter() - t0, 2)
    (out / "config.json").write_text(json.dumps(jsonable(config), indent=1))
    paths = {"report.md": out / "report.md", "config.json": out / "config.json"}
    paths.update({f"figure_{k}": p for k, p in figs.items()})
    return paths
