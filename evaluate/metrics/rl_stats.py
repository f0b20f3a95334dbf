"""Statistics across training seeds (Agarwal et al. 2021, *Deep RL at the Edge of the Statistical Precipice*), in NumPy.

The scores form a matrix ``(n_runs, n_tasks)``: one row per training seed (run), one column per test episode
(task). Following ``rliable`` (whose definitions these reproduce without its pandas/arch/seaborn stack):

* :func:`iqm`: the interquartile mean, the mean of the middle 50 % of all ``n_runs * n_tasks`` scores
  (``scipy.stats.trim_mean(x, 0.25)`` on the flattened matrix);
* :func:`stratified_bootstrap_ci`: a percentile confidence interval of any such aggregate, resampling the runs
  with replacement independently within each task (the stratified bootstrap);
* :func:`probability_of_improvement`: ``P(X > Y)`` of a run of ``X`` scoring above a run of ``Y`` on the same
  task, averaged over tasks (ties count one half), with its stratified-bootstrap CI.

Higher scores are better here; pass e.g. ``-RMSE`` or the relative improvement over a baseline.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy import stats

__all__ = ["iqm", "stratified_bootstrap_ci", "probability_of_improvement", "aggregate_with_ci"]


def _matrix(scores: np.ndarray, name: str = "scores") -> np.ndarray:
    x = np.asarray(scores, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] < 1 or x.shape[1] < 1 or not np.all(np.isfinite(x)):
        raise ValueError(f"{name} must be a finite (n_runs, n_tasks) matrix, got shape {np.shape(scores)}")
    return x


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean of all scores of a ``(n_runs, n_tasks)`` matrix (25 % trimmed from each end)."""
    return float(stats.trim_mean(_matrix(scores).reshape(-1), 0.25))


def stratified_bootstrap_ci(scores: np.ndarray, statistic: Callable[[np.ndarray], float] = iqm, *,
                            reps: int = 2000, confidence: float = 0.95, seed: int = 0) -> tuple[float, float]:
    """Percentile CI of ``statistic`` under the stratified bootstrap: for every replicate, each task's runs are
    resampled with replacement (``rng.integers`` per task), the statistic is recomputed on the resampled matrix."""
    x = _matrix(scores)
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if reps < 1:
        raise ValueError(f"reps must be >= 1, got {reps}")
    n_runs, n_tasks = x.shape
    rng = np.random.default_rng(seed)
    cols = np.arange(n_tasks)
    values = np.empty(reps)
    if statistic is iqm:  # the same draws in a few calls (the same stream), the trimmed means along an axis
        step = max(1, int(4e6 // x.size))
        for r0 in range(0, reps, step):
            rows = rng.integers(0, n_runs, size=(min(step, reps - r0), n_runs, n_tasks))
            values[r0:r0 + rows.shape[0]] = stats.trim_mean(x[rows, cols].reshape(rows.shape[0], -1), 0.25, axis=1)
    else:
        for r in range(reps):
            rows = rng.integers(0, n_runs, size=(n_runs, n_tasks))
            values[r] = statistic(x[rows, cols])
    a = (1 - confidence) / 2
    return float(np.quantile(values, a)), float(np.quantile(values, 1 - a))


def _prob_improvement(x: np.ndarray, y: np.ndarray) -> float:
    # per task, P(X > Y) over all run pairs, ties one half (the Mann-Whitney U statistic / (n_x n_y))
    greater = (x[:, None, :] > y[None, :, :]).mean(axis=(0, 1))
    ties = (x[:, None, :] == y[None, :, :]).mean(axis=(0, 1))
    return float(np.mean(greater + 0.5 * ties))


def probability_of_improvement(x_scores: np.ndarray, y_scores: np.ndarray, *, reps: int = 2000,
                               confidence: float = 0.95, seed: int = 0) -> dict[str, float]:
    """``P(X > Y)`` averaged over tasks, with a stratified-bootstrap CI (both matrices resampled per task).

    ``x_scores`` ``(n_x, n_tasks)`` and ``y_scores`` ``(n_y, n_tasks)`` (a deterministic baseline has one row).
    Returns ``dict(value, low, high)``.
    """
    x, y = _matrix(x_scores, "x_scores"), _matrix(y_scores, "y_scores")
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"x_scores and y_scores need the same tasks, got {x.shape[1]} and {y.shape[1]}")
    rng = np.random.default_rng(seed)
    cols = np.arange(x.shape[1])
    values = np.empty(reps)
    for r in range(reps):
        xr = x[rng.integers(0, x.shape[0], size=x.shape), cols]
        yr = y[rng.integers(0, y.shape[0], size=y.shape), cols]
        values[r] = _prob_improvement(xr, yr)
    a = (1 - confidence) / 2
    return {"value": _prob_improvement(x, y), "low": float(np.quantile(values, a)),
            "high": float(np.quantile(values, 1 - a))}


def aggregate_with_ci(scores: np.ndarray, *, reps: int = 2000, seed: int = 0) -> dict[str, float]:
    """IQM and mean of a ``(n_runs, n_tasks)`` matrix with stratified-bootstrap 95 % CIs."""
    x = _matrix(scores)
    lo, hi = stratified_bootstrap_ci(x, iqm, reps=reps, seed=seed)
    mlo, mhi = stratified_bootstrap_ci(x, lambda m: float(np.mean(m)), reps=reps, seed=seed)
    return {"iqm": iqm(x), "iqm_low": lo, "iqm_high": hi, "mean": float(x.mean()), "mean_low": mlo,
            "mean_high": mhi, "n_runs": int(x.shape[0]), "n_tasks": int(x.shape[1])}
