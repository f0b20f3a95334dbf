"""Write a results directory: tables (Markdown, CSV, JSON, LaTeX), config, time series, figures, report."""

from __future__ import annotations

import json
import re
import shutil
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from evaluate import paper as P
from evaluate import tables
from evaluate.policies import jsonable
from evaluate.provenance import provenance
from evaluate.runner import RunResult, check_identical_episodes


class OutputExistsError(FileExistsError):
    """The results directory exists and ``--overwrite`` was not given (or it is not a results directory)."""


def prepare_out_dir(out: Path, overwrite: bool) -> None:
    """Refuse an existing ``out`` unless ``overwrite``; with it, only an empty directory or one this tool wrote
    (it holds ``config.json``) is replaced, never another directory."""
    out = Path(out)
    if not out.exists():
        return
    if not overwrite:
        raise OutputExistsError(f"results directory {str(out)!r} exists; pass --overwrite to replace it")
    if not out.is_dir():
        raise OutputExistsError(f"{str(out)!r} exists and is not a directory")
    if any(out.iterdir()) and not (out / "config.json").is_file():
        raise OutputExistsError(f"{str(out)!r} is not empty and holds no config.json (not a results directory "
                                "written by this tool); refusing to replace it even with --overwrite")


def clear_out_dir(out: Path) -> None:
    out = Path(out)
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)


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


def make_figures(results: Sequence[RunResult], out: Path) -> dict[tuple[str, str], dict[str, Path]]:
    """The figures of every (experiment, variant) group; returns their paths."""
    from evaluate import figures as F

    figs: dict[tuple[str, str], dict[str, Path]] = {}
    d = out / "figures"
    for (exp, var), rs in tables.groups(results).items():
        stem = f"{_slug(exp)}_{_slug(var)}"
        sc = rs[0].scenario
        entry: dict[str, Path] = {}
        if exp == P.EX1:
            entry["convergence"] = F.convergence_sweep(rs, d / f"{stem}_convergence.png",
                                                       f"Example 1, {var}: M4 tracking error per DOF for each Tc")
        else:
            title = f"{exp} / {var} (scenario {sc['name']}, actuator {sc['actuator']})"
            tc = max(float(r.tc) for r in rs)  # the runs' own Tc: zoom in after the slowest
            zoom = tc if tc < float(sc["duration"]) else 0.0
            entry["trajectory"] = F.trajectory_3d(rs, d / f"{stem}_trajectory3d.png", title)
            entry["tracking"] = F.tracking(rs, d / f"{stem}_tracking.png", title, zoom_start=zoom)
            zooms = [z for z in dict.fromkeys([zoom, float(sc["t_ss"])]) if 0.0 < z < float(sc["duration"])] or [0.0]
            entry["errors"] = F.errors(rs, d / f"{stem}_errors.png", zooms, title)
            entry["control"] = F.control(rs, d / f"{stem}_control.png", title)
            paper = ({k: v for k, v in P.PAPER_TABLE4.items() if k in {r.label for r in rs}}
                     if exp == P.EX2 and var == P.EX2_PAPER_VARIANT else None)
            entry["rmse"] = F.rmse_bars(rs, d / f"{stem}_rmse.png", title, paper=paper)
        figs[(exp, var)] = entry
    return figs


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


def write_outputs(results: Sequence[RunResult], out: Path, *, command: Sequence[str], latex: bool = False,
                  figures: bool = True, paper: bool = False, wall_time: float | None = None,
                  extra_config: Mapping[str, Any] | None = None) -> dict[str, Path]:
    """Write everything into ``out`` (which must have passed :func:`prepare_out_dir`)."""
    from evaluate import report

    t0 = time.perf_counter()
    out = Path(out)
    clear_out_dir(out)
    paths: dict[str, Path] = {}
    config = build_config(results, command, {**(extra_config or {}), "wall_time_simulation_s": wall_time})
    (out / "tables.md").write_text(tables.markdown(results))
    (out / "tables.csv").write_text(tables.to_csv(results))
    paths.update({"tables.md": out / "tables.md", "tables.csv": out / "tables.csv"})
    if latex:
        (out / "tables.tex").write_text(tables.latex(results))
        paths["tables.tex"] = out / "tables.tex"
    write_series(results, out)
    figs = make_figures(results, out) if figures else {}
    title = ("ROVTrack: reproduction of Vo et al. (2025), Examples 1 and 2" if paper
             else "ROVTrack evaluation")
    head = header(config, title, wall_time)
    extra_json: dict[str, Any] = {}
    if paper:
        text, analysis = report.paper_report(results, figs, out, head)
        extra_json["paper_analysis"] = analysis
    else:
        text = report.run_report(results, figs, out, head)
    (out / "report.md").write_text(text)
    paths["report.md"] = out / "report.md"
    results_json = tables.to_json(results, {"identical_episodes": check_identical_episodes(results), **extra_json})
    (out / "results.json").write_text(json.dumps(results_json, indent=1, allow_nan=False))
    paths["results.json"] = out / "results.json"
    config["wall_time_outputs_s"] = round(time.perf_counter() - t0, 3)
    (out / "config.json").write_text(json.dumps(config, indent=1, allow_nan=False))
    paths["config.json"] = out / "config.json"
    return paths
