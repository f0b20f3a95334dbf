"""PNG figures of :class:`evaluate.engine.runner.RunResult` lists (matplotlib, Agg backend).

Time series come from the stored (decimated) series of the first episode of each run; angles are
plotted in degrees, wrenches in N / N·m.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from evaluate.engine.runner import RunResult  # noqa: E402
from rov_gym.spaces import DOF_NAMES as DOF  # noqa: E402
from rov_gym.spaces import WRENCH_NAMES as WRENCH  # noqa: E402

DOF_UNIT = ("m", "m", "m", "deg", "deg", "deg")
WRENCH_UNIT = ("N", "N", "N", "N·m", "N·m", "N·m")
DPI = 110


def _to_plot_units(x: np.ndarray) -> np.ndarray:
    """Pose-like ``(..., 6)`` with angles converted to degrees."""
    y = np.array(x, dtype=float, copy=True)
    y[..., 3:] = np.rad2deg(y[..., 3:])
    return y


def _margins(fig: plt.Figure, *, top: float = 0.94, bottom: float = 0.05, left: float = 0.07,
             right: float = 0.985, hspace: float = 0.25, wspace: float = 0.22) -> None:
    """Fixed margins (fractions of the figure) instead of ``tight_layout``, which draws the figure an extra
    time to measure its labels: about a third of the time of writing the figures."""
    fig.subplots_adjust(top=top, bottom=bottom, left=left, right=right, hspace=hspace, wspace=wspace)


def _save(fig: plt.Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _colors(n: int) -> list[str]:
    return [f"C{i % 10}" for i in range(n)]


def _end_index(r: RunResult) -> int:
    """Last stored sample of episode 0 that lies before its end (divergence)."""
    t_end = float(np.asarray(r.metrics["t_end"])[0])
    return int(np.searchsorted(r.series["t"], t_end, side="right"))


def trajectory_3d(runs: Sequence[RunResult], path: Path, title: str = "") -> Path:
    """3-D path of every run's first episode against the reference (z down)."""
    fig = plt.figure(figsize=(7.5, 6.5))
    ax = fig.add_subplot(111, projection="3d")
    ref = runs[0].series["eta_d"][0]
    ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], "k--", lw=1.2, label="reference")
    for r, c in zip(runs, _colors(len(runs)), strict=True):
        k = _end_index(r)
        p = r.series["eta"][0, :k]
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color=c, lw=1.0, label=r.label)
        ax.scatter(*p[0, :3], color=c, s=12)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m, down)")
    ax.invert_zaxis()
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(title, fontsize=10)
    _margins(fig, top=0.95, bottom=0.03, left=0.0, right=0.97)
    return _save(fig, path)


def tracking(runs: Sequence[RunResult], path: Path, title: str = "", zoom_start: float | None = None) -> Path:
    """Pose per DOF against the reference; right column: a zoom on ``t >= zoom_start`` (the tracking error there)."""
    ncol = 2 if zoom_start is not None else 1
    fig, axes = plt.subplots(6, ncol, figsize=(6.5 * ncol, 11), sharex="col", squeeze=False)
    t = runs[0].series["t"]
    ref = _to_plot_units(runs[0].series["eta_d"][0])
    for j in range(6):
        ax = axes[j, 0]
        ax.plot(t, ref[:, j], "k--", lw=1.2, label="reference")
        for r, c in zip(runs, _colors(len(runs)), strict=True):
            k = _end_index(r)
            ax.plot(t[:k], _to_plot_units(r.series["eta"][0, :k])[:, j], color=c, lw=0.9, label=r.label)
        ax.set_ylabel(f"{DOF[j]} ({DOF_UNIT[j]})")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, ncol=min(5, len(runs) + 1))
    axes[-1, 0].set_xlabel("t (s)")
    if zoom_start is not None:
        _error_column(runs, axes[:, 1], zoom_start, absolute=False)
        axes[0, 1].set_title(f"tracking error, zoom t ≥ {zoom_start:g} s", fontsize=9)
    fig.suptitle(title, fontsize=10)
    _margins(fig, left=0.08 if ncol == 2 else 0.13)
    return _save(fig, path)


def _error_column(runs: Sequence[RunResult], axes: Sequence[plt.Axes], t_from: float = 0.0,
                  absolute: bool = False) -> None:
    t = runs[0].series["t"]
    mask = t >= t_from - 1e-9
    for j, ax in enumerate(axes):
        hi = 0.0
        for r, c in zip(runs, _colors(len(runs)), strict=True):
            k = _end_index(r)
            e = _to_plot_units(r.series["error"][0])[:, j]
            m = mask.copy()
            m[k:] = False
            if not m.any():
                continue
            y = np.abs(e[m]) if absolute else e[m]
            ax.plot(t[m], y, color=c, lw=0.8, label=r.label)
            finite = np.abs(e[m])[np.isfinite(e[m])]
            if finite.size:
                hi = max(hi, float(np.percentile(finite, 99.5)))
        if hi > 0 and not absolute:
            ax.set_ylim(-1.15 * hi, 1.15 * hi)
        if absolute:
            ax.set_yscale("log")
        ax.set_ylabel(f"e_{DOF[j]} ({DOF_UNIT[j]})")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t (s)")


def errors(runs: Sequence[RunResult], path: Path, zoom_start: float | Sequence[float], title: str = "") -> Path:
    """Tracking error ``eta - eta_d`` per DOF: whole run, then one zoomed column per start in ``zoom_start``."""
    starts = [float(zoom_start)] if isinstance(zoom_start, (int, float)) else [float(z) for z in zoom_start]
    fig, axes = plt.subplots(6, 1 + len(starts), figsize=(6.2 * (1 + len(starts)), 11), sharex="col",
                             squeeze=False)
    _error_column(runs, axes[:, 0], 0.0)
    axes[0, 0].set_title("whole run", fontsize=9)
    for c, z in enumerate(starts, start=1):
        _error_column(runs, axes[:, c], z)
        axes[0, c].set_title(f"zoom, t ≥ {z:g} s", fontsize=9)
    axes[0, 0].legend(fontsize=7, ncol=min(4, len(runs)))
    fig.suptitle(title, fontsize=10)
    _margins(fig, left=0.06)
    return _save(fig, path)


def control(runs: Sequence[RunResult], path: Path, title: str = "") -> Path:
    """Requested (left) and applied (right) forces and moments per DOF."""
    fig, axes = plt.subplots(6, 2, figsize=(13, 11), sharex=True)
    t = runs[0].series["t"]
    for j in range(6):
        for col, key in enumerate(("tau_request", "tau_applied")):
            ax = axes[j, col]
            for r, c in zip(runs, _colors(len(runs)), strict=True):
                k = _end_index(r)
                ax.plot(t[:k], r.series[key][0, :k, j], color=c, lw=0.6, label=r.label, alpha=0.85)
            ax.set_ylabel(f"{WRENCH[j]} ({WRENCH_UNIT[j]})")
            ax.grid(alpha=0.3)
    axes[0, 0].set_title("requested wrench τ_request", fontsize=9)
    axes[0, 1].set_title("applied wrench τ_applied", fontsize=9)
    axes[0, 0].legend(fontsize=7, ncol=min(4, len(runs)))
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    fig.suptitle(title, fontsize=10)
    _margins(fig)
    return _save(fig, path)


def rmse_bars(runs: Sequence[RunResult], path: Path, title: str = "",
              paper: Mapping[str, Sequence[float]] | None = None) -> Path:
    """RMSE per DOF (log scale), one panel per window role; the paper's values as hatched bars."""
    roles = [ro for ro in ("whole", "tc", "ss") if all(ro in r.window_roles for r in runs)]
    fig, axes = plt.subplots(1, len(roles), figsize=(5.2 * len(roles), 4.2), squeeze=False, sharey=True)
    n = len(runs) + (len(paper) if paper else 0)
    width = 0.8 / max(n, 1)
    x = np.arange(6)
    for ax, role in zip(axes[0], roles, strict=True):
        i = 0
        for r, c in zip(runs, _colors(len(runs)), strict=True):
            v = np.nanmean(np.asarray(r.metrics[f"rmse[{r.window_roles[role]}]"], dtype=float), axis=0) \
                if np.isfinite(np.asarray(r.metrics[f"rmse[{r.window_roles[role]}]"], dtype=float)).any() \
                else np.full(6, np.nan)
            ax.bar(x + (i - (n - 1) / 2) * width, v, width, color=c, label=r.label)
            i += 1
        if paper:
            for (name, vals), c in zip(paper.items(), _colors(len(paper)), strict=True):
                ax.bar(x + (i - (n - 1) / 2) * width, vals, width, facecolor="none", edgecolor=c, hatch="///",
                       label=f"paper {name}")
                i += 1
        ax.set_yscale("log")
        ax.set_xticks(x, [f"E_{d}" for d in DOF])
        label = runs[0].window_roles[role]
        ax.set_title({"whole": "whole run", "tc": "t ≥ Tc", "ss": "t ≥ t_ss"}[role] + f" ({label})", fontsize=9)
        ax.grid(axis="y", alpha=0.3, which="major")
    axes[0, 0].set_ylabel("RMSE (m, rad)")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(8, len(labels)), fontsize=8, frameon=False)
    fig.suptitle(title, fontsize=10)
    _margins(fig, top=0.86, bottom=0.2, left=0.07 if len(roles) > 1 else 0.16, wspace=0.08)
    return _save(fig, path)


def convergence_sweep(runs: Sequence[RunResult], path: Path, title: str = "") -> Path:
    """Example 1: |e_j(t)| per DOF (log scale) for each Tc, the predefined time Tc marked (dashed, same colour)
    and the convergence band (dotted)."""
    fig, axes = plt.subplots(3, 2, figsize=(12, 9.5), sharex=True)
    axes = axes.T.ravel()
    colors = _colors(len(runs))
    for j, ax in enumerate(axes):
        for r, c in zip(runs, colors, strict=True):
            t = r.series["t"]
            e = np.abs(_to_plot_units(r.series["error"][0])[:, j])
            k = _end_index(r)
            tc = float(r.tc)
            ax.plot(t[:k], np.maximum(e[:k], 1e-9), color=c, lw=1.0, label=f"Tc = {tc:g} s")
            ax.axvline(tc, color=c, ls="--", lw=0.8)
            settle = float(np.asarray(r.metrics["settling"])[0, j])
            if math.isfinite(settle):
                ax.plot([settle], [_band(r, j)], marker="o", color=c, ms=4)
        band = _band(runs[0], j)
        ax.axhline(band, color="k", ls=":", lw=0.8)
        ax.set_yscale("log")
        ax.set_ylim(bottom=max(1e-6, band / 100))
        ax.set_ylabel(f"|e_{DOF[j]}| ({DOF_UNIT[j]})")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=7, ncol=2)
    for ax in (axes[2], axes[5]):
        ax.set_xlabel("t (s)")
    fig.suptitle(title + "\n(dashed: Tc; dotted: convergence band; dot: measured convergence time)", fontsize=10)
    _margins(fig, top=0.91, bottom=0.06, left=0.08, hspace=0.15, wspace=0.2)
    return _save(fig, path)


def _band(r: RunResult, j: int) -> float:
    """Convergence band of DOF ``j`` in plot units (first episode)."""
    e0 = float(abs(r.series["error"][0, 0, j]))
    b = max(r.spec.rel_band * e0, r.spec.abs_band)
    return math.degrees(b) if j >= 3 else b
