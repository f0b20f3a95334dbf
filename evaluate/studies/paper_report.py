"""The paper reproduction's ``report.md``: the measured tables beside the paper's, and which of its claims hold.

Every sentence is generated from measured numbers; the only literals are the paper's published
Table 4 (:data:`evaluate.studies.paper.PAPER_TABLE4`). A claim "holds" on a window when the measured numbers
satisfy it there; windows are never chosen per method.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from evaluate.engine.runner import RunResult
from evaluate.metrics.tracking import summarize
from evaluate.output import tables
from evaluate.output.report import figure_link as _fig
from evaluate.output.writer import FigureJob, group_figures, write_outputs
from evaluate.studies import paper as P
from rov_gym.spaces import DOF_NAMES as DOF

ROLES = ("whole", "tc", "ss")
ROLE_TEXT = {"whole": "whole run", "tc": "t ≥ Tc", "ss": "t ≥ t_ss"}


def _mean(r: RunResult, key: str) -> np.ndarray:
    return np.asarray(summarize(r.metrics[key], omit_nonfinite=True)["mean"], dtype=float)


def _published(x: float) -> str:
    """A published value with the digits the paper gives (``1.8044e-02``, ``7.157e-03``)."""
    mant, exp = f"{x:.4e}".split("e")
    return f"{mant.rstrip('0').rstrip('.')}e{exp}"


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def _dofs(mask: Sequence[bool]) -> list[str]:
    return [d for d, b in zip(DOF, mask, strict=True) if b]


def _join(items: Sequence[str]) -> str:
    items = list(items)
    if not items:
        return "none"
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def _md(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    return tables.markdown_table(header, rows)


# --------------------------------------------------------------------------------------------------
# Example 2 analysis
# --------------------------------------------------------------------------------------------------
def rmse_ratio(rmse: Mapping[str, np.ndarray], target: str = "M4") -> tuple[np.ndarray, list[str]]:
    """Per DOF ``rmse[target] / min(rmse[others])`` and the name of that best other method."""
    others = [k for k in rmse if k != target]
    stack = np.array([rmse[k] for k in others], dtype=float)  # (n_others, 6)
    with np.errstate(invalid="ignore"):
        safe = np.where(np.isfinite(stack), stack, np.inf)
        best = np.argmin(safe, axis=0)
        best_val = safe[best, np.arange(6)]
        ratio = np.where(np.isfinite(best_val) & (best_val > 0), np.asarray(rmse[target]) / best_val, np.nan)
    return ratio, [others[b] if np.isfinite(safe[b, j]) else "—" for j, b in enumerate(best)]


def analyse_example2(results: Sequence[RunResult]) -> dict[str, Any]:
    """Per variant: RMSE per method and window, the M4 / best-other ratios, effort, chattering, convergence."""
    out: dict[str, Any] = {}
    for r in results:
        if r.spec.experiment != P.EX2:
            continue
        v = out.setdefault(r.spec.variant_name, {"runs": {}, "scenario": r.scenario})
        v["runs"][r.label] = r
    for v in out.values():
        runs: dict[str, RunResult] = v["runs"]
        r0 = next(iter(runs.values()))
        v["tc"] = float(r0.tc)
        v["t_ss"] = float(r0.scenario["t_ss"])
        v["windows"] = {role: r0.window_roles[role] for role in ROLES if role in r0.window_roles}
        v["rmse"] = {role: {name: _mean(r, f"rmse[{lab}]") for name, r in runs.items()}
                     for role, lab in v["windows"].items()}
        v["diverged"] = {name: bool(np.asarray(r.metrics["diverged"]).any()) for name, r in runs.items()}
        if "M4" in runs and len(runs) > 1:
            v["ratio"] = {role: rmse_ratio(v["rmse"][role]) for role in v["windows"]}
        for key in ("effort", "effort_applied", "chattering_total", "chattering_applied_total", "saturated_fraction",
                    "settling_max"):
            v[key] = {name: float(_mean(r, key)) for name, r in runs.items()}
        v["settling"] = {name: _mean(r, "settling") for name, r in runs.items()}
    return out


def paper_ratio() -> tuple[np.ndarray, list[str]]:
    return rmse_ratio({k: np.asarray(v) for k, v in P.PAPER_TABLE4.items()})


def _lowest(values: Mapping[str, float], target: str = "M4") -> tuple[bool, str, float]:
    """Whether ``target`` has the lowest finite value; the best other method and ``target / best other``."""
    others = {k: x for k, x in values.items() if k != target and math.isfinite(x)}
    if target not in values or not math.isfinite(values[target]) or not others:
        return False, "—", math.nan
    best = min(others, key=others.get)
    return values[target] < others[best], best, values[target] / others[best] if others[best] > 0 else math.nan


def example2_claims(a: Mapping[str, Any]) -> list[dict[str, str]]:
    """One row per (claim, variant, window): holds / does not hold and the measured evidence."""
    rows = []
    for variant, v in a.items():
        if "ratio" not in v:
            continue
        for role in v["windows"]:
            ratio, best = v["ratio"][role]
            low = ratio < 1.0
            evidence = (f"M4 lowest in {_join(_dofs(low))}" if low.all() else
                        f"M4 lowest in {_join(_dofs(low))}; not in "
                        + _join([f"{d} ({b} better, ratio {x:.2f})" for d, b, x, ok in zip(DOF, best, ratio, low,
                                                                                           strict=True) if not ok]))
            rows.append({"claim": "lowest RMSE in every DOF", "variant": variant,
                         "window": f"{ROLE_TEXT[role]} ({v['windows'][role]})",
                         "holds": "yes" if low.all() else "no", "evidence": evidence})
        for key, claim, unit in (("effort", "less control effort (∫‖τ_request‖² dt)", "N²s"),
                                 ("effort_applied", "less control effort (∫‖τ_applied‖² dt)", "N²s"),
                                 ("chattering_total", "less chattering (total variation of τ_request)", "N"),
                                 ("chattering_applied_total", "less chattering (total variation of τ_applied)",
                                  "N")):
            ok, best, ratio = _lowest(v[key])
            m4 = v[key].get("M4", math.nan)
            rows.append({"claim": claim, "variant": variant, "window": "whole run",
                         "holds": "yes" if ok else "no",
                         "evidence": f"M4 {tables.fmt(m4)} {unit}; best other {best} "
                                     f"{tables.fmt(v[key].get(best))} {unit} (M4 / best other = {ratio:.3g})"})
        st = v["settling"].get("M4")
        if st is not None:
            late = ~(st <= v["tc"])
            rows.append({"claim": "M4's errors converge within Tc in every DOF", "variant": variant,
                         "window": f"Tc = {v['tc']:g} s", "holds": "no" if late.any() else "yes",
                         "evidence": "convergence times " + ", ".join(f"{d} {tables.fmt_time(x)}"
                                                                       for d, x in zip(DOF, st, strict=True))})
    return rows


# --------------------------------------------------------------------------------------------------
# Example 1 analysis
# --------------------------------------------------------------------------------------------------
def _bound(r: RunResult) -> float:
    """The analytical bound ``T*(Tcs) + T*(Tcr)`` the controller reports, else from ``agents.m4_bound``."""
    b = r.policy.get("settling_time_bound")
    if isinstance(b, (int, float)):
        return float(b)
    p = r.policy.get("params", {})
    try:
        from agents import m4_bound

        tc = float(r.tc)
        return float(m4_bound(p.get("tcs") or tc, p.get("tcr") or tc, p.get("sigma1", 1.0), p.get("sigma2", 1.0),
                              p.get("sigma3", 1.0)))
    except Exception:  # noqa: BLE001 - the bound is optional information
        return math.nan


def analyse_example1(results: Sequence[RunResult]) -> dict[str, Any]:
    """Per variant and Tc: M4's convergence time per DOF, Tc, the bound, the saturated fraction before Tc."""
    out: dict[str, Any] = {}
    for r in results:
        if r.spec.experiment != P.EX1:
            continue
        v = out.setdefault(r.spec.variant_name, {"rows": [], "scenario": r.scenario, "policy": r.policy})
        settle = _mean(r, "settling")
        tc = float(r.tc)
        duration = float(r.scenario["duration"])
        bound = _bound(r)
        v["rows"].append({
            "tc": tc, "bound": bound, "settling": settle, "first_entry": _mean(r, "first_entry"),
            "late_tc": ~(settle <= tc * (1 + 1e-9)),
            # "not settled" within the record exceeds the bound only if the record reaches the bound
            "late_bound": (settle > bound * (1 + 1e-9)) | (np.isnan(settle) & (duration >= bound)),
            "bound_beyond_record": (np.isnan(settle) & (duration < bound)),
            "sat_before_tc": float(_mean(r, "saturated_fraction_before_tc")),
            "diverged": bool(np.asarray(r.metrics["diverged"]).any()), "run": r,
            "e0": np.asarray(r.series["error"][0, 0], dtype=float),
        })
    for v in out.values():
        v["rows"].sort(key=lambda row: row["tc"])
    return out


def _row_at(v: Mapping[str, Any] | None, tc: float) -> Mapping[str, Any] | None:
    if not v:
        return None
    for row in v["rows"]:
        if math.isclose(row["tc"], tc):
            return row
    return None


def _secs(x: float) -> str:
    return f"{x:.2f} s" if math.isfinite(x) else "not settled"


def _by_dof(cases: Sequence[tuple[Mapping[str, Any], int]]) -> str:
    """``"phi at Tc = 4, 5 s; theta at Tc = 4 s"``."""
    by: dict[str, list[str]] = {}
    for row, j in cases:
        by.setdefault(DOF[j], []).append(f"{row['tc']:g}")
    return "; ".join(f"{d} at Tc = {', '.join(tcs)} s" for d, tcs in by.items())


def _compare(cases: Sequence[tuple[Mapping[str, Any], int, float]]) -> str:
    """``"phi (Tc = 4 s: 9.69 s → 0.85 s, ...)"``: this variant's time → the comparison variant's."""
    by: dict[str, list[str]] = {}
    for row, j, other in cases:
        by.setdefault(DOF[j], []).append(f"Tc = {row['tc']:g} s: {_secs(row['settling'][j])} → {_secs(other)}")
    return "; ".join(f"{d} ({', '.join(items)})" for d, items in by.items())


def _in_time(v: Mapping[str, Any] | None, row: Mapping[str, Any], j: int) -> tuple[bool | None, float]:
    """Whether DOF ``j`` converges within Tc in variant ``v`` at ``row``'s Tc (``None``: not measured), and when."""
    other = _row_at(v, row["tc"])
    if other is None:
        return None, math.nan
    return bool(not other["late_tc"][j]), float(other["settling"][j])


def _timing_lines(v: Mapping[str, Any]) -> tuple[list[str], list[tuple[Mapping[str, Any], int]]]:
    """The convergence times against Tc and the analytical bound; returns the lines and the late (Tc, DOF) cases."""
    lines: list[str] = []
    frac = [np.nanmax(row["settling"]) / row["tc"] for row in v["rows"] if np.isfinite(row["settling"]).all()]
    n_unsettled = sum(1 for row in v["rows"] if not np.isfinite(row["settling"]).all())
    if frac:
        span = f"{min(frac):.2f}" if len(frac) == 1 else f"{min(frac):.2f}–{max(frac):.2f}"
        where = (f"{len(frac)} of the {len(v['rows'])} values of Tc" if n_unsettled
                 else f"all {len(frac)} values of Tc")
        lines.append(f"Convergence time of the slowest DOF / Tc: {span}, over {where} where every DOF "
                     "settles within the record (the paper: the actual time \"closely follows\" Tc).")
    late = [(row, j) for row in v["rows"] for j in range(6) if row["late_tc"][j]]
    if not late:
        lines.append(f"Every DOF converges within Tc for all {len(v['rows'])} values of Tc.")
        return lines, late
    lines.append(f"Convergence time above Tc in {len(late)} of {6 * len(v['rows'])} (Tc, DOF) cases: "
                 f"{_by_dof(late)}.")
    over = [(row, j) for row, j in late if row["late_bound"][j]]
    within = [(row, j) for row, j in late if not row["late_bound"][j] and not row["bound_beyond_record"][j]]
    if within:
        lines.append(f"{len(within)} of them stay within the analytical bound T*(Tcs) + T*(Tcr) "
                     f"(reaching plus sliding phase, larger than Tc): {_by_dof(within)}.")
    if over:
        lines.append(f"{len(over)} exceed the bound as well (marked †).")
    beyond = [(row, j) for row, j in late if row["bound_beyond_record"][j]]
    if beyond:
        lines.append(f"{len(beyond)} are not settled by the end of the record ({v['scenario']['duration']:g} s) "
                     f"while the bound lies beyond it, so whether they meet the bound is not measured: "
                     f"{_by_dof(beyond)}.")
    return lines, late


def _classify_late(variant: str, late: Sequence[tuple[Mapping[str, Any], int]], a: Mapping[str, Any]
                   ) -> dict[str, list]:
    """The late cases by the one-respect comparison that explains them (``cg``, ``restoring``, ``sat_alone``,
    ``sat_and_cg``) or ``unexplained``."""
    ideal, cg0, restoring = a.get("bluerov2"), a.get("bluerov2_cg0"), a.get("bluerov2+restoring")
    cases: dict[str, list] = {"cg": [], "restoring": [], "sat_alone": [], "sat_and_cg": [], "unexplained": []}
    for row, j in late:
        explained = False
        if variant == "bluerov2":
            ok, t_other = _in_time(cg0, row, j)
            if ok:
                cases["cg"].append((row, j, t_other))
                explained = True
            ok, t_other = _in_time(restoring, row, j)
            if ok:
                cases["restoring"].append((row, j, t_other))
                explained = True
        elif variant == "benzon" and row["sat_before_tc"] > 0:
            ok_ideal, t_ideal = _in_time(ideal, row, j)
            ok_cg0, _ = _in_time(cg0, row, j)
            if ok_ideal:
                cases["sat_alone"].append((row, j, t_ideal))
                explained = True
            elif ok_ideal is False and ok_cg0:
                cases["sat_and_cg"].append((row, j, t_ideal))
                explained = True
        if not explained:
            cases["unexplained"].append((row, j))
    return cases


def _cause_lines(cases: Mapping[str, list], v: Mapping[str, Any]) -> list[str]:
    """The sentences of :func:`_classify_late`'s cases."""
    lines: list[str] = []
    if cases["cg"]:
        lines.append("CG offset: the same controller on the vehicle without CG offset (`bluerov2_cg0`) converges "
                     f"in time: {_compare(cases['cg'])}. The restoring moment of the offset r_g is not in the "
                     "nominal model, so the fuzzy system has to learn it while the error converges.")
    if cases["restoring"]:
        lines.append("Restoring forces: M4 with g(eta) in its nominal model (`bluerov2+restoring`, beyond the "
                     f"paper) converges in time: {_compare(cases['restoring'])}.")
    sat_alone, sat_and_cg = cases["sat_alone"], cases["sat_and_cg"]
    if sat_alone or sat_and_cg:
        fr = sorted({row["tc"]: row["sat_before_tc"] for row, _, _ in sat_alone + sat_and_cg}.items())
        sat_text = ", ".join(f"{_pct(x)} at Tc = {tc:g} s" for tc, x in fr)
        lines.append(f"Thrust limits: the thrusters saturate in {sat_text} of the control periods before Tc "
                     "(the guarantee assumes unbounded control).")
        if sat_alone:
            lines.append(f"With the ideal actuator (`bluerov2`) these converge in time: {_compare(sat_alone)}.")
        if sat_and_cg:
            lines.append("These are late with the ideal actuator too (`bluerov2`), where the CG offset explains "
                         f"them (see above): {_by_dof([(r, j) for r, j, _ in sat_and_cg])}.")
    if cases["unexplained"]:
        lines.append(f"Not explained by the CG offset, the restoring forces or saturation in these runs: "
                     f"{_by_dof(cases['unexplained'])}. Theorem 3 requires the fuzzy approximation error to stay "
                     f"below chi = {_chi_text(v)}, which the adaptive law does not enforce during the transient.")
    return lines


def explain_example1(a: Mapping[str, Any]) -> dict[str, list[str]]:
    """Sentences per variant: which DOF exceed Tc (and the bound) for which Tc, and the measured evidence of why.

    Causes are inferred only from comparisons between measured variants that differ in one respect:
    the CG offset (``bluerov2`` against ``bluerov2_cg0``, both with the ideal actuator), the thrust limits
    (``benzon`` against ``bluerov2`` with the ideal actuator, with the fraction of saturated control periods
    before Tc) and the restoring forces in the nominal model (``bluerov2`` against the beyond-the-paper
    variant). Cases none of them explains are reported as such.
    """
    out: dict[str, list[str]] = {}
    for variant, v in a.items():
        lines, late = _timing_lines(v)
        if late:
            lines += _cause_lines(_classify_late(variant, late, a), v)
        out[variant] = lines
    return out


def _chi_text(v: Mapping[str, Any]) -> str:
    chi = v.get("policy", {}).get("params", {}).get("chi")
    if isinstance(chi, list) and chi:
        vals = sorted(set(chi))
        return ", ".join(f"{c:g}" for c in vals)
    return "chi" if chi is None else f"{chi}"


# --------------------------------------------------------------------------------------------------
# rendering
# --------------------------------------------------------------------------------------------------
def _rmse_rows(v: Mapping[str, Any], role: str) -> list[list[str]]:
    return [[name] + [tables.fmt(x) for x in vals] for name, vals in v["rmse"][role].items()]


def _ratio_cell(x: float, best: str) -> str:
    return "—" if not math.isfinite(x) else f"{x:.3g} ({best})"


def render_example2(a: Mapping[str, Any], figures: Mapping[tuple[str, str], dict[str, Path]], out_dir: Path
                    ) -> str:
    parts = ["## Example 2: helix tracking (paper-example-2, M1–M4)"]
    pr, pb = paper_ratio()
    for variant, v in a.items():
        sc = v["scenario"]
        is_paper = variant == P.EX2_PAPER_VARIANT
        title = ("the paper's setting: " if is_paper else "variant: ") + (
            f"actuator `{sc['actuator']}`, current {tuple(sc['current_ned'])} m/s, vehicle `{sc['vehicle']}`")
        parts.append(f"### {variant} — {title}")
        parts.append(f"Tc = {v['tc']:g} s, t_ss = {v['t_ss']:g} s, {sc['duration']:g} s at dt = {sc['dt']:g} s. "
                     "RMSE in m (x, y, z) and rad (phi, theta, psi).")
        if is_paper:
            parts.append("**Table 4 of the paper** (published values):\n\n"
                         + _md(["Method", *(f"E_{d}" for d in DOF)],
                               [[k] + [_published(x) for x in vals] for k, vals in P.PAPER_TABLE4.items()]))
        for role in v["windows"]:
            parts.append(f"**Ours, {ROLE_TEXT[role]} ({v['windows'][role]})**:\n\n"
                         + _md(["Method", *(f"E_{d}" for d in DOF)], _rmse_rows(v, role)))
        if "ratio" in v:
            rows = []
            if is_paper:
                rows.append(["paper, Table 4"] + [_ratio_cell(x, b) for x, b in zip(pr, pb, strict=True)])
            for role in v["windows"]:
                ratio, best = v["ratio"][role]
                rows.append([f"ours, {ROLE_TEXT[role]}"] + [_ratio_cell(x, b) for x, b in zip(ratio, best,
                                                                                              strict=True)])
            parts.append("**Ratio M4 / best other method per DOF** (below 1: M4 has the lowest RMSE; the best "
                         "other method in brackets):\n\n" + _md(["", *(f"E_{d}" for d in DOF)], rows))
        rows = []
        for name in v["effort"]:
            rows.append([name, tables.fmt(v["effort"][name]), tables.fmt(v["effort_applied"][name]),
                         tables.fmt(v["chattering_total"][name]), tables.fmt(v["chattering_applied_total"][name]),
                         _pct(v["saturated_fraction"][name]) if math.isfinite(v["saturated_fraction"][name]) else "—",
                         *[tables.fmt_time(x) for x in v["settling"][name]],
                         "diverged" if v["diverged"][name] else "ok"])
        parts.append("**Control and convergence** (effort ∫‖τ‖² dt summed over the DOFs, forces in N and moments "
                     "in N·m; chattering = "
                     "total variation Σ|Δτ|; saturated = control periods with a thruster at its limit; convergence "
                     "time = last exit from the band |e| ≤ max(2 % |e(0)|, 1e-3), s):\n\n"
                     + _md(["Method", "effort req.", "effort applied", "TV req.", "TV applied", "saturated",
                            *(f"t_{d}" for d in DOF), "status"], rows))
        figs = figures.get((P.EX2, variant), {})
        shown = [_fig(figs.get(k), out_dir, f"{variant} {k}") for k in ("trajectory", "errors", "control", "rmse")]
        shown = [s for s in shown if s]
        if shown:
            parts.append("\n\n".join(shown))
    return "\n\n".join(parts)


def render_example1(a: Mapping[str, Any], figures: Mapping[tuple[str, str], dict[str, Path]], out_dir: Path
                    ) -> str:
    parts = ["## Example 1: predefined-time convergence (paper-example-1, M4)",
             "Convergence time = last exit from the band |e| ≤ max(2 % |e(0)|, 1e-3) per DOF, in s. "
             "Bound = T*(Tcs) + T*(Tcr) with Tcs = Tcr = Tc (docs/model.md#d7), the controller's own analytical "
             "worst case; the paper claims every time is at most Tc. Cells above Tc are marked **bold**, "
             "above the bound with a †."]
    why = explain_example1(a)
    for variant, v in a.items():
        sc = v["scenario"]
        beyond = variant in P.EX1_BEYOND
        desc = (f"vehicle `{sc['vehicle']}`, actuator `{sc['actuator']}`"
                + (", **beyond the paper**: M4 with the restoring forces g(eta) in its nominal model" if beyond
                   else ""))
        parts.append(f"### {variant} — {desc}")
        rows = []
        for row in v["rows"]:
            cells = []
            for j in range(6):
                c = tables.fmt_time(row["settling"][j])
                if row["late_tc"][j]:
                    c = f"**{c}**" + ("†" if row["late_bound"][j] else "")
                cells.append(c)
            rows.append([f"{row['tc']:g}", f"{row['bound']:.2f}" if math.isfinite(row["bound"]) else "—", *cells,
                         _join(_dofs(row["late_tc"])) if row["late_tc"].any() else "none",
                         _pct(row["sat_before_tc"]) if math.isfinite(row["sat_before_tc"]) else "—"])
        parts.append(_md(["Tc (s)", "bound (s)", *(f"t_{d}" for d in DOF), "DOF > Tc", "saturated, t < Tc"], rows))
        parts.append("\n".join(f"- {line}" for line in why.get(variant, [])))
        fig = figures.get((P.EX1, variant), {}).get("convergence")
        if fig is not None:
            parts.append(_fig(fig, out_dir, f"Example 1, {variant}: |e| per DOF for each Tc"))
    return "\n\n".join(parts)


def render_claims(claims: Sequence[Mapping[str, str]], ex1: Mapping[str, Any]) -> str:
    rows = [[c["claim"], c["variant"], c["window"], c["holds"], c["evidence"]] for c in claims]
    for variant, v in ex1.items():
        late = [(row["tc"], DOF[j]) for row in v["rows"] for j in range(6) if row["late_tc"][j]]
        n = len(v["rows"]) * 6
        rows.append(["Example 1: every convergence time ≤ Tc", variant, "Tc = " + ", ".join(
            f"{row['tc']:g}" for row in v["rows"]) + " s", "no" if late else "yes",
            f"{n - len(late)} of {n} (Tc, DOF) pairs within Tc" + (
                "; late: " + ", ".join(f"{d}@{tc:g}" for tc, d in late) if late else "")])
    return "## Which of the paper's claims hold\n\n" + _md(["Claim", "Variant", "Window", "Holds", "Measured"], rows)


def paper_report(results: Sequence[RunResult], figures: Mapping[tuple[str, str], dict[str, Path]], out_dir: Path,
                 header: str) -> tuple[str, dict[str, Any]]:
    """The reproduction report (Markdown) and the analysis numbers behind it (JSON-friendly)."""
    ex2 = analyse_example2(results)
    ex1 = analyse_example1(results)
    claims = example2_claims(ex2)
    parts = [header, render_claims(claims, ex1)]
    if ex2:
        parts.append(render_example2(ex2, figures, out_dir))
    if ex1:
        parts.append(render_example1(ex1, figures, out_dir))
    parts.append("## All tables\n\nThe full per-run tables (every window, convergence, control) are in "
                 "`tables.md`, `tables.csv` and `results.json`; the time series in `series/`.")
    analysis = {
        "claims": claims,
        "example2": {var: {"ratio": {role: {"ratio": r.tolist(), "best_other": b} for role, (r, b) in
                                     v.get("ratio", {}).items()},
                           "rmse": {role: {k: x.tolist() for k, x in d.items()} for role, d in v["rmse"].items()},
                           "windows": v["windows"]}
                     for var, v in ex2.items()},
        "example1": {var: [{"tc": row["tc"], "bound": row["bound"], "settling": row["settling"].tolist(),
                            "late_tc": _dofs(row["late_tc"]), "late_bound": _dofs(row["late_bound"]),
                            "saturated_fraction_before_tc": row["sat_before_tc"]} for row in v["rows"]]
                     for var, v in ex1.items()},
        "example1_explanations": explain_example1(ex1),
        "paper_ratio": {"ratio": paper_ratio()[0].tolist(), "best_other": paper_ratio()[1]},
    }
    return "\n\n".join(parts) + "\n", analysis


# --------------------------------------------------------------------------------------------------
# the paper's results directory
# --------------------------------------------------------------------------------------------------
def paper_figures(exp: str, var: str, rs: Sequence[RunResult], d: Path, stem: str) -> list[FigureJob]:
    """Example 1: M4's convergence for each Tc; Example 2: the generic figures, with the published Table 4
    beside the measured RMSE in the paper's setting."""
    if exp == P.EX1:
        title = f"Example 1, {var}: M4 tracking error per DOF for each Tc"
        return [((exp, var), "convergence", "convergence_sweep", (rs, d / f"{stem}_convergence.png", title), {})]
    paper = ({k: v for k, v in P.PAPER_TABLE4.items() if k in {r.label for r in rs}}
             if exp == P.EX2 and var == P.EX2_PAPER_VARIANT else None)
    return group_figures(exp, var, rs, d, stem, paper=paper)


def _paper_report_writer(results: Sequence[RunResult], figures: Mapping[tuple[str, str], dict[str, Path]],
                         out_dir: Path, header: str) -> tuple[str, dict[str, Any]]:
    text, analysis = paper_report(results, figures, out_dir, header)
    return text, {"paper_analysis": analysis}


def write_paper_outputs(results: Sequence[RunResult], out: Path, **kwargs: Any) -> dict[str, Path]:
    """:func:`evaluate.output.writer.write_outputs` with the paper's title, report and figures."""
    return write_outputs(results, out, title="ROVTrack: reproduction of Vo et al. (2025), Examples 1 and 2",
                         report=_paper_report_writer, figure_plan=paper_figures, **kwargs)
