"""Summary tables of :class:`evaluate.engine.runner.RunResult` lists: Markdown, CSV, JSON and LaTeX.

Every statistic is over the seeds of a run: mean, sample standard deviation and worst case (the
maximum; larger is worse for every metric here). Diverged episodes are excluded from the
statistics and counted in the ``diverged`` column. Windows are labelled ``t>=<start>s``.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from evaluate.engine.policies import jsonable
from evaluate.engine.runner import RunResult
from evaluate.metrics.tracking import summarize
from rov_gym.spaces import DOF_NAMES as DOF
from rov_gym.spaces import WRENCH_NAMES as WRENCH

#: metric key -> (description, unit, per-DOF?)
METRIC_INFO: dict[str, tuple[str, str, bool]] = {
    "rmse": ("RMSE per DOF", "m | rad", True),
    "rmse_position": ("position RMSE sqrt(E_x^2+E_y^2+E_z^2)", "m", False),
    "rmse_attitude": ("attitude RMSE sqrt(E_phi^2+E_theta^2+E_psi^2)", "rad", False),
    "first_entry": ("first entry into the convergence band", "s", True),
    "settling": ("convergence time (after the last exit from the band)", "s", True),
    "settling_max": ("convergence time, slowest DOF", "s", False),
    "effort": ("control effort ∫||tau_request||² dt", "N²s", False),
    "effort_per_dof": ("control effort per DOF ∫tau_request_j² dt", "N²s | N²m²s", True),
    "effort_applied": ("applied effort ∫||tau_applied||² dt", "N²s", False),
    "chattering": ("chattering: total variation Σ|Δtau_request| per DOF", "N | N·m", True),
    "chattering_total": ("chattering: total variation of tau_request, all DOFs", "N", False),
    "chattering_applied_total": ("total variation of tau_applied, all DOFs", "N", False),
    "max_abs_tau": ("max |tau_request| per DOF", "N | N·m", True),
    "max_abs_tau_applied": ("max |tau_applied| per DOF", "N | N·m", True),
    "saturated_fraction": ("fraction of control periods with a saturated thruster", "1", False),
    "saturated_fraction_before_tc": ("saturated fraction over t < Tc", "1", False),
}


def split_key(key: str) -> tuple[str, str | None]:
    """``"rmse[t>=5.0s]" -> ("rmse", "t>=5.0s")``; ``"effort" -> ("effort", None)``."""
    if key.endswith("]") and "[" in key:
        base, _, rest = key.partition("[")
        return base, rest[:-1]
    return key, None


def fmt(x: Any, digits: int = 3) -> str:
    """Scientific notation with ``digits`` decimals; ``"—"`` for NaN / None."""
    if x is None:
        return "—"
    x = float(x)
    if not math.isfinite(x):
        return "—"
    if x == 0.0:
        return "0"
    return f"{x:.{digits}e}"


def fmt_time(x: Any) -> str:
    """Seconds with 2 decimals; ``"not settled"`` for NaN."""
    if x is None or not math.isfinite(float(x)):
        return "not settled"
    return f"{float(x):.2f}"


def summary(r: RunResult) -> dict[str, dict[str, np.ndarray]]:
    """``metric key -> {mean, std, worst, n}`` over the run's episodes (diverged ones excluded)."""
    out = {}
    for key, vals in r.metrics.items():
        if key in ("diverged", "pitch_singular", "t_end"):
            continue
        out[key] = summarize(vals, omit_nonfinite=True)
    return out


def cell(stats: dict[str, np.ndarray], idx: Any = (), time: bool = False) -> str:
    """``mean`` or ``mean ± std`` (more than one episode); ``idx`` picks a DOF."""
    mean = np.asarray(stats["mean"])[idx]
    n = int(np.asarray(stats["n"])[idx])
    f = fmt_time if time else fmt
    if n <= 1:
        return f(mean)
    return f"{f(mean)} ± {f(np.asarray(stats['std'])[idx])}"


def diverged_text(r: RunResult) -> str:
    div = np.asarray(r.metrics["diverged"], dtype=bool)
    if not div.any():
        return "0"
    times = ", ".join(f"{t:.2f}s" for t in np.asarray(r.metrics["t_end"])[div])
    return f"{int(div.sum())}/{div.size} (at {times})"


# --------------------------------------------------------------------------------------------------
# grouping
# --------------------------------------------------------------------------------------------------
def groups(results: Iterable[RunResult]) -> dict[tuple[str, str], list[RunResult]]:
    """Results grouped by (experiment, variant), in first-seen order."""
    out: dict[tuple[str, str], list[RunResult]] = {}
    for r in results:
        out.setdefault((r.spec.experiment, r.spec.variant_name), []).append(r)
    return out


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """The project's one Markdown table writer (no trailing newline)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


ROLE_NAMES = {"whole": "whole run", "tc": "t ≥ Tc", "ss": "t ≥ t_ss"}


def roles_of(rs: Sequence[RunResult]) -> list[str]:
    """Window roles present in any of the runs, in the order whole, tc, ss, extras (one per distinct set
    of labels: a role that is the same window as an earlier one in every run is skipped)."""
    order: list[str] = []
    for r in rs:
        for role in r.window_roles:
            if role not in order:
                order.append(role)
    order.sort(key=lambda ro: (["whole", "tc", "ss"].index(ro) if ro in ROLE_NAMES else 3, ro))
    out: list[str] = []
    for role in order:
        labels = [r.window_roles.get(role) for r in rs]
        if any(all(r.window_roles.get(prev) == lab for r, lab in zip(rs, labels, strict=True)) for prev in out):
            continue
        out.append(role)
    return out


def role_title(role: str, rs: Sequence[RunResult]) -> str:
    """``"t ≥ Tc (t>=5.0s)"``; ``"t ≥ Tc (per row)"`` when the runs' windows differ."""
    labels = {r.window_roles.get(role) for r in rs} - {None}
    name = ROLE_NAMES.get(role, role)
    also = [ROLE_NAMES[o] for o in ROLE_NAMES if o != role and all(r.window_roles.get(o) == r.window_roles.get(role)
                                                                    for r in rs)]
    name = " = ".join([name, *also])
    return f"{name} ({labels.pop()})" if len(labels) == 1 else f"{name} (per row: window start = that row's value)"


# --------------------------------------------------------------------------------------------------
# Markdown
# --------------------------------------------------------------------------------------------------
def markdown_group(rs: Sequence[RunResult], heading_level: int = 3) -> str:
    """All tables of one (experiment, variant): RMSE per window, convergence, control."""
    h = "#" * heading_level
    r0 = rs[0]
    n_ep = r0.n_episodes
    stats = [summary(r) for r in rs]
    seeds = r0.seeds if len(r0.seeds) <= 10 else f"{r0.seeds[:5]}… ({len(r0.seeds)} seeds)"
    stat_note = "mean ± std over seeds" if n_ep > 1 else "one episode"
    parts = [f"Scenario `{r0.scenario['name']}`, seeds {seeds} ({stat_note}); diverged episodes are excluded "
             "from the statistics."]
    for role in roles_of(rs):
        rows = []
        for r, s in zip(rs, stats, strict=True):
            label = r.window_roles.get(role)
            if label is None:
                rows.append([r.label] + ["—"] * 8)
                continue
            rows.append([r.label] + [cell(s[f"rmse[{label}]"], j) for j in range(6)]
                        + [cell(s[f"rmse_position[{label}]"]), cell(s[f"rmse_attitude[{label}]"])])
        parts.append(f"{h} RMSE, window {role_title(role, rs)}\n\nUnits: m (x, y, z), rad (phi, theta, psi).\n\n"
                     + markdown_table(["Policy", *(f"E_{d}" for d in DOF), "position", "attitude"], rows))
        if n_ep > 1:
            rows = [[r.label] + ([fmt(s[f"rmse[{r.window_roles[role]}]"]["worst"][j]) for j in range(6)]
                                 if role in r.window_roles else ["—"] * 6) for r, s in zip(rs, stats, strict=True)]
            parts.append(f"Worst case over seeds, window {role_title(role, rs)}:\n\n"
                         + markdown_table(["Policy", *DOF], rows))
    band = r0.spec
    rows = []
    for r, s in zip(rs, stats, strict=True):
        rows.append([r.label] + [cell(s["settling"], j, time=True) for j in range(6)]
                    + [cell(s["settling_max"], time=True)])
    parts.append(f"{h} Convergence time (s)\n\nLast exit from the band |e| ≤ max({band.rel_band:g}·|e(0)|, "
                 f"{band.abs_band:g}) per DOF (\"not settled\": outside the band at the end).\n\n"
                 + markdown_table(["Policy", *DOF, "slowest"], rows))
    rows = []
    for r, s in zip(rs, stats, strict=True):
        rows.append([r.label, cell(s["effort"]), cell(s["effort_applied"]), cell(s["chattering_total"]),
                     cell(s["chattering_applied_total"]), cell(s["saturated_fraction"]),
                     " / ".join(f"{v:.3g}" for v in np.asarray(s["max_abs_tau"]["mean"]).ravel()),
                     diverged_text(r)])
    parts.append(f"{h} Control\n\nEffort ∫‖τ‖² dt, chattering = total variation Σ|Δτ| over all DOFs "
                 "(requested and applied wrench), saturated = fraction of control periods with a thruster at "
                 "its limit, max |τ_request| per DOF (X/Y/Z in N, K/M/N in N·m).\n\n"
                 + markdown_table(["Policy", "effort (req.)", "effort (applied)", "TV(τ req.)", "TV(τ applied)",
                              "saturated", "max |τ| X/Y/Z/K/M/N", "diverged"], rows))
    return "\n\n".join(parts)


def markdown(results: Sequence[RunResult], heading_level: int = 2) -> str:
    """Markdown tables of every (experiment, variant) group."""
    out = []
    for (exp, var), rs in groups(results).items():
        out.append(f"{'#' * heading_level} {exp} / {var}\n\n" + markdown_group(rs, heading_level + 1))
    return "\n\n".join(out) + "\n"


# --------------------------------------------------------------------------------------------------
# CSV (long format) and JSON
# --------------------------------------------------------------------------------------------------
CSV_FIELDS = ("experiment", "variant", "scenario", "policy", "metric", "window", "dof", "mean", "std", "worst",
              "n_finite", "n_episodes", "n_diverged", "unit")


def rows_long(results: Sequence[RunResult]) -> list[dict[str, Any]]:
    """One row per (run, metric, window, DOF) with mean / std / worst over seeds."""
    rows = []
    for r in results:
        n_div = int(np.asarray(r.metrics["diverged"]).sum())
        for key, s in summary(r).items():
            base, window = split_key(key)
            unit = METRIC_INFO.get(base, ("", "", False))[1]
            mean = np.atleast_1d(s["mean"])
            names = DOF if base.startswith(("rmse", "first_entry", "settling")) else WRENCH
            for j in range(mean.size):
                dof = names[j] if mean.size == 6 else "total"
                if mean.size == 6 and " | " in unit:  # per-DOF unit: linear DOFs first, angular last
                    unit_j = unit.split(" | ")[0 if j < 3 else 1]
                else:
                    unit_j = unit
                rows.append({"experiment": r.spec.experiment, "variant": r.spec.variant_name,
                             "scenario": r.scenario["name"], "policy": r.label, "metric": base,
                             "window": window or "", "dof": dof, "mean": _num(mean[j]),
                             "std": _num(np.atleast_1d(s["std"])[j]), "worst": _num(np.atleast_1d(s["worst"])[j]),
                             "n_finite": int(np.atleast_1d(s["n"])[j]), "n_episodes": r.n_episodes,
                             "n_diverged": n_div, "unit": unit_j})
    return rows


def _num(x: Any) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def csv_text(rows: Sequence[Mapping[str, Any]], fields: Sequence[str] | None = None) -> str:
    """The project's one CSV writer: ``fields`` (default: the first row's keys) as the header; ``None`` and
    non-finite floats are written as empty cells. No rows and no fields give an empty string."""
    fields = list(fields) if fields is not None else (list(rows[0]) if rows else [])
    if not fields:
        return ""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    w.writeheader()
    for row in rows:
        w.writerow({k: ("" if v is None or (isinstance(v, float) and not math.isfinite(v)) else v)
                    for k, v in row.items()})
    return buf.getvalue()


def to_csv(results: Sequence[RunResult]) -> str:
    return csv_text(rows_long(results), CSV_FIELDS)


def to_json(results: Sequence[RunResult], extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Everything measured: per-run summaries and per-episode values (NaN -> null)."""
    runs = []
    for r in results:
        runs.append({
            "key": r.key, "experiment": r.spec.experiment, "variant": r.spec.variant_name,
            "scenario": r.scenario["name"], "policy": r.label, "policy_spec": jsonable(r.spec.policy),
            "overrides": jsonable(dict(r.spec.overrides)), "tags": jsonable(dict(r.spec.tags)),
            "seeds": r.seeds, "tc": r.tc, "tc_source": r.tc_source, "windows": r.windows,
            "window_roles": r.window_roles, "fingerprints": r.fingerprints,
            "convergence_band": {"rel": r.spec.rel_band, "abs": r.spec.abs_band},
            "wall_time_s": round(r.wall_time, 3), "steps": r.steps,
            "summary": {k: {st: _nullify(v) for st, v in s.items()} for k, s in summary(r).items()},
            "episodes": {k: _nullify(v) for k, v in r.metrics.items()},
        })
    out = {"metrics": {k: {"description": d, "unit": u} for k, (d, u, _) in METRIC_INFO.items()}, "runs": runs}
    if extra:
        out.update(jsonable(extra))
    return out


def _nullify(v: Any) -> Any:
    arr = np.asarray(v)
    if arr.dtype == bool:
        return arr.tolist()
    arr = arr.astype(float)
    if not arr.ndim:
        return _num(arr)
    return np.where(np.isfinite(arr), arr, None).tolist()  # NaN / inf -> null (strict JSON)


# --------------------------------------------------------------------------------------------------
# LaTeX
# --------------------------------------------------------------------------------------------------
def _tex_num(x: Any) -> str:
    if x is None or not math.isfinite(float(x)):
        return "--"
    mant, exp = f"{float(x):.3e}".split("e")
    return f"${mant}\\times10^{{{int(exp)}}}$"


def latex(results: Sequence[RunResult]) -> str:
    """booktabs RMSE tables (one per group and window), mean over seeds."""
    names = {"x": "E_x", "y": "E_y", "z": "E_z", "phi": "E_\\phi", "theta": "E_\\theta", "psi": "E_\\psi"}
    out = ["% generated by python -m evaluate; needs \\usepackage{booktabs}"]
    for (exp, var), rs in groups(results).items():
        stats = [summary(r) for r in rs]
        for role in roles_of(rs):
            out.append("\\begin{table}[t]\n\\centering")
            caption = f"RMSE, {exp} / {var}, window {role_title(role, rs)}"
            out.append(f"\\caption{{{_tex_escape(caption)}}}")
            out.append("\\begin{tabular}{l" + "r" * 6 + "}\n\\toprule")
            out.append("Method & " + " & ".join(f"${names[d]}$" for d in DOF) + " \\\\\n\\midrule")
            for r, s in zip(rs, stats, strict=True):
                label = r.window_roles.get(role)
                vals = " & ".join(_tex_num(s[f"rmse[{label}]"]["mean"][j]) if label else "--" for j in range(6))
                out.append(f"{_tex_escape(r.label)} & {vals} \\\\")
            out.append("\\bottomrule\n\\end{tabular}\n\\end{table}\n")
    return "\n".join(out)


def _tex_escape(s: str) -> str:
    for a, b in (("_", "\\_"), ("%", "\\%"), ("&", "\\&"), ("#", "\\#")):
        s = s.replace(a, b)
    return s
