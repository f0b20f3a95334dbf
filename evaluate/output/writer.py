"""Write a results directory: tables (Markdown, CSV, JSON, LaTeX), config, time series, figures, report."""

from __future__ import annotations

import json
import re
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from evaluate.engine.policies import jsonable
from evaluate.engine.provenance import provenance
from evaluate.engine.runner import RunResult, check_identical_episodes
from evaluate.output import tables


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.+=-]+", "_", text).strip("_") or "run"


def build_config(results: Sequence[RunResult], command: Sequence[str], extra: Mapping[str, Any] | None = None
                 ) -> dict[str, Any]:
    scenarios: dict[str, Any] = {}
    for r in results:
        scenarios.setdefault(f"{r.spec.experiment}/{r.spec.variant_name}", r.scenario)
    cfg = {
        **provenance(command),
        "scenarios": scenarios,
        "runs": [{"key": r.key, "experiment": r.spec.experiment, "variant": r.spec.variant_name,
                  "scenario": r.scenario["name"], "overrides": dict(r.spec.overrides), "policy": r.policy,
                  "seeds": r.seeds, "tc": r.tc, "tc_source": r.tc_source, "windows": r.windows,
                  "window_roles": r.window_roles,
                  "convergence_band": {"rel": r.spec.rel_band, "abs": r.spec.abs_band},
                  "decimate": int(round((r.series["t"][1] - r.series["t"][0]) / r.scenario["dt"]))
                  if r.series["t"].size > 1 else 1,
                  "fingerprints": r.fingerprints}
                 for r in results],
        "identical_episodes": check_identical_episodes(results),
    }
    if extra:
        cfg.update(extra)
    return jsonable(cfg)


def write_series(results: Sequence[RunResult], out: Path) -> list[Path]:
    paths = []
    d = out / "series"
    d.mkdir(parents=True, exist_ok=True)
    for r in results:
        path = d / f"{_slug(r.spec.experiment)}__{_slug(r.spec.variant_name)}__{_slug(r.label)}.npz"
        np.savez_compressed(path, seeds=np.asarray(r.seeds), fingerprints=np.asarray(r.fingerprints),
                            dt=np.float64(r.scenario["dt"]), **r.series,
                            **{f"episode_{k}": v for k, v in r.episodes.items()})
        paths.append(path)
    return paths


#: A figure job: ``(group, figure name, function of evaluate.output.figures, args, kwargs)``.
FigureJob = tuple[tuple[str, str], str, str, tuple, dict]
#: The figure jobs of one ``(experiment, variant)`` group: ``plan(experiment, variant, runs, figure_dir, stem)``.
FigurePlan = Callable[[str, str, Sequence[RunResult], Path, str], list[FigureJob]]
#: A study's report: ``report(results, figures, out_dir, header) -> (Markdown, extra results.json entries)``.
ReportWriter = Callable[[Sequence[RunResult], Mapping[tuple[str, str], dict[str, Path]], Path, str],
                        tuple[str, dict[str, Any]]]


def group_figures(exp: str, var: str, rs: Sequence[RunResult], d: Path, stem: str,
                  paper: Mapping[str, Sequence[float]] | None = None) -> list[FigureJob]:
    """The figures of one group: 3-D trajectory, tracking (zoomed in after the slowest run's Tc), errors,
    control and RMSE bars (beside ``paper``'s published RMSE when given)."""
    sc = rs[0].scenario
    title = f"{exp} / {var} (scenario {sc['name']}, actuator {sc['actuator']})"
    tc = max(float(r.tc) for r in rs)  # the runs' own Tc: zoom in after the slowest
    zoom = tc if tc < float(sc["duration"]) else 0.0
    zooms = [z for z in dict.fromkeys([zoom, float(sc["t_ss"])]) if 0.0 < z < float(sc["duration"])] or [0.0]
    return [((exp, var), "trajectory", "trajectory_3d", (rs, d / f"{stem}_trajectory3d.png", title), {}),
            ((exp, var), "tracking", "tracking", (rs, d / f"{stem}_tracking.png", title), {"zoom_start": zoom}),
            ((exp, var), "errors", "errors", (rs, d / f"{stem}_errors.png", zooms, title), {}),
            ((exp, var), "control", "control", (rs, d / f"{stem}_control.png", title), {}),
            ((exp, var), "rmse", "rmse_bars", (rs, d / f"{stem}_rmse.png", title), {"paper": paper})]


def make_figures(results: Sequence[RunResult], out: Path, workers: int | None = None,
                 plan: FigurePlan = group_figures) -> dict[tuple[str, str], dict[str, Path]]:
    """The figures of every (experiment, variant) group, chosen by ``plan``; returns their paths.

    The figures are independent: drawn in ``workers`` processes (default: up to 2, one per CPU).
    """
    figs: dict[tuple[str, str], dict[str, Path]] = {}
    jobs: list[FigureJob] = []
    d = out / "figures"
    for (exp, var), rs in tables.groups(results).items():
        figs[(exp, var)] = {}
        jobs += plan(exp, var, rs, d, f"{_slug(exp)}_{_slug(var)}")
    for (group, name, *_), path in zip(jobs, _draw_figures([j[2:] for j in jobs], workers), strict=True):
        figs[group][name] = path
    return figs


# The figure jobs of the pool's children, inherited through fork (results are not pickled to them).
_FIGURE_JOBS: list[tuple[str, tuple, dict]] = []


def _draw_one(i: int) -> Path:
    from evaluate.output import figures as F

    function, args, kwargs = _FIGURE_JOBS[i]
    return getattr(F, function)(*args, **kwargs)


def _draw_figures(jobs: list[tuple[str, tuple, dict]], workers: int | None) -> list[Path]:
    """Draw ``(figure function, args, kwargs)`` jobs, in forked processes when there are several CPUs."""
    import multiprocessing as mp
    import os

    global _FIGURE_JOBS
    n = min(2, os.cpu_count() or 1) if workers is None else int(workers)
    _FIGURE_JOBS = jobs
    try:
        if n > 1 and len(jobs) > 1 and "fork" in mp.get_all_start_methods():
            with mp.get_context("fork").Pool(n) as pool:
                return pool.map(_draw_one, range(len(jobs)), chunksize=1)
        return [_draw_one(i) for i in range(len(jobs))]
    finally:
        _FIGURE_JOBS = []


def header(config: Mapping[str, Any], title: str, wall_time: float | None) -> str:
    v = config.get("versions", {})
    git = config.get("git") or {}
    rev = f"{git['commit'][:12]}{' (with uncommitted changes)' if git.get('dirty') else ''}" if git else "unknown"
    ident = config.get("identical_episodes", {})
    same = ident.get("all")
    lines = [f"# {title}", "",
             f"Generated by `{config.get('command', '')}` on {config.get('created_utc', '')} — rovtrack "
             f"{v.get('rovtrack', '?')}, git {rev}, Python {v.get('python', '?')}."]
    if wall_time is not None:
        lines.append(f"Wall time of the evaluation: {wall_time:.1f} s.")
    lines.append("")
    lines.append("Every number below is measured in this run, except the rows and columns marked *paper*, which "
                 "are the published values. Same episodes for every policy of a variant (initial observation, "
                 "plant parameters, current and sensor noise compared): "
                 + ("**yes**." if same else f"**no**: {ident.get('groups')}."))
    return "\n".join(lines)


def run_report_writer(results: Sequence[RunResult], figures: Mapping[tuple[str, str], dict[str, Path]], out_dir: Path,
               header: str) -> tuple[str, dict[str, Any]]:
    """The :data:`ReportWriter` of an ordinary run (:func:`evaluate.output.report.run_report`)."""
    from evaluate.output import report

    return report.run_report(results, figures, out_dir, header), {}


def write_outputs(results: Sequence[RunResult], out: Path, *, command: Sequence[str], latex: bool = False,
                  figures: bool = True, wall_time: float | None = None,
                  extra_config: Mapping[str, Any] | None = None, title: str = "ROVTrack evaluation",
                  report: ReportWriter = run_report_writer, figure_plan: FigurePlan = group_figures) -> dict[str, Path]:
    """Write everything into ``out``: an empty directory, the temporary one of
    :func:`evaluate.cli_common.results_directory`, which moves it into place when complete.

    A study passes its own ``title``, ``report`` and ``figure_plan`` (e.g.
    :func:`evaluate.studies.paper_report.write_paper_outputs`)."""
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    config = build_config(results, command, {**(extra_config or {}), "wall_time_simulation_s": wall_time})
    (out / "tables.md").write_text(tables.markdown(results))
    (out / "tables.csv").write_text(tables.to_csv(results))
    paths.update({"tables.md": out / "tables.md", "tables.csv": out / "tables.csv"})
    if latex:
        (out / "tables.tex").write_text(tables.latex(results))
        paths["tables.tex"] = out / "tables.tex"
    write_series(results, out)
    figs = make_figures(results, out, plan=figure_plan) if figures else {}
    text, extra_json = report(results, figs, out, header(config, title, wall_time))
    (out / "report.md").write_text(text)
    paths["report.md"] = out / "report.md"
    results_json = tables.to_json(results, {"identical_episodes": check_identical_episodes(results), **extra_json})
    (out / "results.json").write_text(json.dumps(results_json, indent=1, allow_nan=False))
    paths["results.json"] = out / "results.json"
    config["wall_time_outputs_s"] = round(time.perf_counter() - t0, 3)
    (out / "config.json").write_text(json.dumps(config, indent=1, allow_nan=False))
    paths["config.json"] = out / "config.json"
    return paths
