"""Tracking and control metrics on recorded time series (docs/model.md#metrics).

The one metrics module of the project: ``evaluate``'s runner and reports, the robustness study,
``evaluate.studies.compare`` and the residual environment's episode statistics all use it. Pure NumPy (plus
``scipy.stats.t`` for confidence intervals); no simulation code.

Conventions
-----------
* ``t``: sample times, shape ``(T,)``, strictly increasing, shared by all episodes of a batch.
* ``e``: per-DOF tracking error, shape ``(T, 6)`` or batched ``(n_episodes, T, 6)``. docs/model.md#metrics writes
  ``eta_d - eta``; the controllers' ``e1 = eta - eta_d`` works as well, since every metric here uses
  ``e**2`` or ``|e|`` only.
  The time axis is always ``-2``. **Angle errors (phi, theta, psi) must already be wrapped to the
  smallest signed angle by the caller** (e.g. with :func:`rov_gym.kinematics.ssa`); these functions
  treat every column as a plain real number and do not wrap anything.
* ``tau``: applied wrench, shape ``(T, 6)`` or ``(n_episodes, T, 6)``; time axis ``-2``.
* ``saturated``: boolean saturation flag per sample, shape ``(T,)`` or ``(n_episodes, T)``; time axis ``-1``.

Per-episode outputs have the batch shape ``(...)`` with a trailing DOF axis ``(..., 6)`` where stated.
The DOF count is not hard-coded: any trailing size ``D`` works and is returned as ``(..., D)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats

from rov_gym.kinematics import ssa

__all__ = [
    "T_START_RTOL",
    "in_window",
    "window_label",
    "rmse",
    "convergence_times",
    "control_effort",
    "control_effort_per_dof",
    "chattering",
    "chattering_total",
    "saturated_fraction",
    "max_abs",
    "CVAR_LEVEL",
    "summarize",
    "paired_difference_ci",
    "tracking_error",
    "metric_windows",
    "episode_metrics",
    "RunningTrackingMetrics",
]


# --------------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------------
def _series(x: np.ndarray, name: str) -> np.ndarray:
    """Return ``x`` as a float array of shape ``(..., T, D)`` with ``T >= 1``."""
    arr = np.asarray(x, dtype=float)
    if arr.ndim < 2:
        raise ValueError(f"'{name}' must have shape (T, D) or (n_episodes, T, D); got shape {arr.shape}")
    if arr.shape[-2] == 0:
        raise ValueError(f"'{name}' has no time samples (shape {arr.shape})")
    return arr


def _times(t: np.ndarray, n_samples: int, name_series: str) -> np.ndarray:
    """Return ``t`` as a 1-D strictly increasing float array matching ``n_samples``."""
    tt = np.asarray(t, dtype=float)
    if tt.ndim != 1:
        raise ValueError(f"'t' must be 1-D with shape (T,); got shape {tt.shape}")
    if tt.shape[0] != n_samples:
        raise ValueError(f"'t' has {tt.shape[0]} samples but '{name_series}' has {n_samples} along its time axis")
    if not np.all(np.isfinite(tt)):
        raise ValueError("'t' must be finite")
    if tt.shape[0] > 1 and not np.all(np.diff(tt) > 0.0):
        raise ValueError("'t' must be strictly increasing")
    return tt


#: Window starts are compared with a relative tolerance, so that ``t = k * dt`` computed in floating point
#: (``5000 * 1e-3`` may be ``4.999999999``) still falls in the window ``t >= 5``.
T_START_RTOL = 1e-9


def in_window(t: np.ndarray, t_start: float) -> np.ndarray:
    """Boolean mask of the samples with ``t >= t_start`` (up to :data:`T_START_RTOL` relative to ``t_start``)."""
    t_start = float(t_start)
    return np.asarray(t) >= t_start - T_START_RTOL * max(1.0, abs(t_start))


def window_label(t_start: float) -> str:
    """Explicit label of the window ``t >= t_start``.

    ``window_label(5) == "t>=5.0s"``, ``window_label(0.25) == "t>=0.25s"`` (shortest exact repr, no rounding).
    """
    return f"t>={float(t_start)!r}s"


# --------------------------------------------------------------------------------------------------
# tracking accuracy
# --------------------------------------------------------------------------------------------------
def rmse(e: np.ndarray, t: np.ndarray | None = None, t_start: float = 0.0) -> np.ndarray:
    """Per-DOF root-mean-square error ``sqrt(mean(e**2))`` over the samples with ``t >= t_start``.

    Parameters
    ----------
    e:
        Error, ``(T, D)`` or ``(n_episodes, T, D)``; angle columns already wrapped (smallest signed angle).
    t:
        Sample times ``(T,)``. May be omitted only when ``t_start == 0`` (whole run).
    t_start:
        Start of the window (inclusive). ``0.0`` with ``t`` omitted means the whole run; with ``t``
        given the window is ``t >= t_start`` (so a run starting at ``t < 0`` is clipped).

    Returns
    -------
    Array ``(..., D)`` (``(D,)`` for a single episode). The mean is an unweighted sample mean, so
    uniform sampling is assumed for it to equal the time average.

    Raises
    ------
    ValueError
        If ``t`` is missing while ``t_start != 0``, or the window ``t >= t_start`` holds no sample
        (message names ``'t_start'``).
    """
    ee = _series(e, "e")
    if t is None:
        if t_start != 0.0:
            raise ValueError(f"'t' is required when t_start != 0 (got t_start={t_start})")
        window = ee
    else:
        tt = _times(t, ee.shape[-2], "e")
        mask = in_window(tt, t_start)
        if not np.any(mask):
            raise ValueError(f"empty window: no sample with t >= t_start={t_start} (t spans [{tt[0]}, {tt[-1]}])")
        window = ee[..., mask, :]
    return np.sqrt(np.mean(window**2, axis=-2))


def convergence_times(
    e: np.ndarray, t: np.ndarray, rel_band: float = 0.02, abs_band: float = 1e-3
) -> tuple[np.ndarray, np.ndarray]:
    """First entry into, and settling in, the band ``|e| <= max(rel_band * |e(0)|, abs_band)``.

    The band is computed per episode and per DOF from that episode's own initial error ``e[..., 0, :]``.

    Returns
    -------
    first_entry, settling:
        Two arrays ``(..., D)``.

        * ``first_entry``: time of the first sample inside the band; ``NaN`` if the error is never inside.
        * ``settling`` ("last exit" time): time of the first sample from which the error stays inside
          the band until the end of the record, i.e. the sample right after the last exit. ``NaN`` if
          the last sample is outside the band (never settled within the record). If the error is
          inside from the first sample on, it equals ``t[0]``.

        Time resolution is one sample: the true crossing lies in ``(t[k-1], t[k]]``.
        Non-finite errors count as outside the band.
    """
    ee = _series(e, "e")
    tt = _times(t, ee.shape[-2], "e")
    if rel_band < 0.0 or abs_band < 0.0:
        raise ValueError(f"'rel_band' and 'abs_band' must be >= 0 (got {rel_band}, {abs_band})")
    band = np.maximum(rel_band * np.abs(ee[..., :1, :]), abs_band)  # (..., 1, D)
    inside = np.abs(ee) <= band  # NaN -> False
    n = ee.shape[-2]

    ever = inside.any(axis=-2)
    first_idx = np.argmax(inside, axis=-2)
    first_entry = np.where(ever, tt[first_idx], np.nan)

    # number of trailing inside samples: the run of True at the end of the record
    outside_rev = ~inside[..., ::-1, :]
    any_out = outside_rev.any(axis=-2)
    trailing = np.where(any_out, np.argmax(outside_rev, axis=-2), n)
    settle_idx = np.clip(n - trailing, 0, n - 1)
    settling = np.where(trailing > 0, tt[settle_idx], np.nan)
    return first_entry, settling


# --------------------------------------------------------------------------------------------------
# control effort and smoothness
# --------------------------------------------------------------------------------------------------
def control_effort_per_dof(tau: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Per-DOF effort ``∫ tau_j(t)**2 dt`` with a zero-order hold (left-rectangle rule).

    ``sum_{k=0}^{T-2} tau[k, j]**2 * (t[k+1] - t[k])``: each sample is held over the interval that
    it starts, so the last sample (which starts no interval) does not contribute. A single-sample
    record has zero effort. Returns ``(..., D)``.
    """
    tu = _series(tau, "tau")
    tt = _times(t, tu.shape[-2], "tau")
    dt = np.diff(tt)  # (T-1,)
    return np.einsum("...kd,k->...d", tu[..., :-1, :] ** 2, dt)


def control_effort(tau: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Total effort ``∫ ||tau(t)||_2**2 dt`` per episode (ZOH, see :func:`control_effort_per_dof`); ``(...)``."""
    return control_effort_per_dof(tau, t).sum(axis=-1)


def chattering(tau: np.ndarray) -> np.ndarray:
    """Per-DOF total variation ``sum_k |tau[k+1, j] - tau[k, j]|``; returns ``(..., D)``.

    Depends only on the sample sequence (not on ``dt``); compare methods at the same control rate.
    """
    tu = _series(tau, "tau")
    return np.abs(np.diff(tu, axis=-2)).sum(axis=-2)


def chattering_total(tau: np.ndarray) -> np.ndarray:
    """Total variation summed over DOFs, ``sum_j chattering(tau)[..., j]``; returns ``(...)``."""
    return chattering(tau).sum(axis=-1)


def saturated_fraction(saturated: np.ndarray) -> np.ndarray:
    """Fraction of samples flagged saturated, over the last (time) axis: ``(T,) -> ()``, ``(n, T) -> (n,)``."""
    s = np.asarray(saturated)
    if s.ndim < 1 or s.shape[-1] == 0:
        raise ValueError(f"'saturated' must have shape (T,) or (n_episodes, T) with T >= 1; got {s.shape}")
    return np.mean(s.astype(bool), axis=-1)


def max_abs(tau: np.ndarray) -> np.ndarray:
    """Per-DOF peak magnitude ``max_k |tau[k, j]|``; returns ``(..., D)``."""
    tu = _series(tau, "tau")
    return np.max(np.abs(tu), axis=-2)


# --------------------------------------------------------------------------------------------------
# statistics over episodes / seeds
# --------------------------------------------------------------------------------------------------
#: Level of the CVaR reported by :func:`summarize` (the mean of the worst 10 % of the episodes).
CVAR_LEVEL = 0.9


def summarize(values: np.ndarray, axis: int = 0, cvar_level: float = CVAR_LEVEL, *, omit_nonfinite: bool = False,
              confidence: float = 0.95) -> dict[str, np.ndarray]:
    """The one summary over episodes along ``axis`` (larger values are taken as worse).

    Returns a dict of arrays (the shape of ``values`` with ``axis`` removed):

    * ``"mean"``;
    * ``"std"``: sample standard deviation, ``ddof=1`` when ``n > 1``, else ``0``;
    * ``"worst"``: the maximum;
    * ``"cvar90"``: the 90 % CVaR, mean of the ``k = max(1, ceil(n * (1 - cvar_level)))`` largest
      values (the worst 10 %, at least one sample); the key is ``f"cvar{round(100 * cvar_level)}"``;
    * ``"ci_low"``, ``"ci_high"``: Student-t ``confidence`` interval of the mean (NaN when ``n < 2``);
    * ``"n"``: the number of episodes summarised.

    With ``omit_nonfinite=False`` NaNs (e.g. never-settled convergence times) propagate into every
    statistic of that entry. With ``omit_nonfinite=True`` non-finite entries (diverged episodes) are left
    out entry by entry: ``n`` counts the finite ones and an entry with none is NaN.
    """
    v = np.moveaxis(np.asarray(values, dtype=float), axis, 0)
    if v.shape[0] == 0:
        raise ValueError("'values' is empty along the summary axis")
    if not 0.0 <= cvar_level < 1.0:
        raise ValueError(f"'cvar_level' must be in [0, 1) (got {cvar_level})")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"'confidence' must be in (0, 1) (got {confidence})")
    if omit_nonfinite:
        finite = np.isfinite(v)
        v = np.where(finite, v, np.nan)
        n = finite.sum(axis=0)
    else:
        finite = np.ones(v.shape, dtype=bool)
        n = np.full(v.shape[1:], v.shape[0])
    cvar_key = f"cvar{round(100 * cvar_level)}"
    with np.errstate(invalid="ignore", divide="ignore"):
        total = np.where(finite, v, 0.0).sum(axis=0) if omit_nonfinite else v.sum(axis=0)
        mean = np.where(n > 0, total / np.maximum(n, 1), np.nan)
        dev = np.where(finite, v - mean, 0.0) if omit_nonfinite else v - mean
        std = np.where(n > 1, np.sqrt(np.sum(dev**2, axis=0) / np.maximum(n - 1, 1)), 0.0)
        std = np.where(n > 0, std, np.nan)
        worst = np.max(np.where(finite, v, -np.inf), axis=0) if omit_nonfinite else v.max(axis=0)
        worst = np.where(n > 0, worst, np.nan)
        # CVaR: sort ascending (NaN last), average the k largest of the n summarised values
        k = np.maximum(1, np.ceil(np.round(n * (1.0 - cvar_level), 9))).astype(int)
        srt = np.sort(v, axis=0)
        rank = np.arange(v.shape[0]).reshape((-1,) + (1,) * (v.ndim - 1))
        tail = (rank >= n - k) & (rank < n)
        cvar = np.where(n > 0, np.where(tail, srt, 0.0).sum(axis=0) / k, np.nan)
        if not omit_nonfinite:
            cvar = np.where(np.isnan(v).any(axis=0), np.nan, cvar)
        half = stats.t.ppf(0.5 * (1.0 + confidence), df=np.maximum(n - 1, 1)) * std / np.sqrt(np.maximum(n, 1))
        half = np.where(n > 1, half, np.nan)
    return {
        "mean": np.asarray(mean),
        "std": np.asarray(std),
        "worst": np.asarray(worst),
        cvar_key: np.asarray(cvar),
        "ci_low": np.asarray(mean - half),
        "ci_high": np.asarray(mean + half),
        "n": np.asarray(n),
    }


def paired_difference_ci(a: np.ndarray, b: np.ndarray, confidence: float = 0.95) -> dict[str, Any]:
    """Paired mean difference ``b - a`` over episodes (axis 0) with a Student-t confidence interval.

    ``a[i]`` and ``b[i]`` must come from the same episode (same seed / initial condition). Extra
    trailing axes (e.g. DOF) are handled elementwise.

    Returns ``dict(mean, low, high, n, relative, relative_low, relative_high)`` where ``mean = mean(b - a)``,
    ``[low, high] = mean ∓ t_{(1+confidence)/2, n-1} * std(b - a, ddof=1) / sqrt(n)``,
    ``relative = (mean(b) - mean(a)) / mean(a)`` and ``[relative_low, relative_high] = [low, high] / mean(a)``
    (``inf``/``NaN`` where ``mean(a) == 0``).

    Raises
    ------
    ValueError
        If shapes differ, fewer than two pairs are given, or ``confidence`` is not in ``(0, 1)``.
    """
    aa = np.asarray(a, dtype=float)
    bb = np.asarray(b, dtype=float)
    if aa.shape != bb.shape:
        raise ValueError(f"'a' and 'b' must have the same shape (got {aa.shape} and {bb.shape})")
    if aa.ndim == 0 or aa.shape[0] < 2:
        raise ValueError(f"need at least 2 paired episodes along axis 0 of 'a'/'b' (got shape {aa.shape})")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"'confidence' must be in (0, 1) (got {confidence})")
    n = aa.shape[0]
    d = bb - aa
    mean = d.mean(axis=0)
    se = d.std(axis=0, ddof=1) / math.sqrt(n)
    half = stats.t.ppf(0.5 * (1.0 + confidence), df=n - 1) * se
    mean_a = aa.mean(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        relative = (bb.mean(axis=0) - mean_a) / mean_a
        relative_low, relative_high = (mean - half) / mean_a, (mean + half) / mean_a
    return {
        "mean": np.asarray(mean),
        "low": np.asarray(mean - half),
        "high": np.asarray(mean + half),
        "n": n,
        "relative": np.asarray(relative),
        "relative_low": np.asarray(relative_low),
        "relative_high": np.asarray(relative_high),
    }


# --------------------------------------------------------------------------------------------------
# one episode batch: the tracking error, the windows, every metric
# --------------------------------------------------------------------------------------------------
def tracking_error(eta: np.ndarray, eta_d: np.ndarray) -> np.ndarray:
    """``e = eta - eta_d``, the angle errors as smallest signed angles.

    See docs/model.md#conventions and :func:`rov_gym.kinematics.ssa`.
    """
    e = np.asarray(eta, dtype=float) - np.asarray(eta_d, dtype=float)
    e[..., 3:] = ssa(e[..., 3:])
    return e


def metric_windows(duration: float, tc: float, t_ss: float,
                   extra: Sequence[float] = ()) -> tuple[dict[str, float], dict[str, str]]:
    """RMSE windows (``label -> t_start``) and their roles (``"whole"``, ``"tc"``, ``"ss"``, ``"extra<i>"`` -> label).

    Windows are the whole run, ``t >= Tc``, ``t >= t_ss`` and the extras; one that starts at or after
    the end of the run is left out (with its role). Two roles may share a window (``Tc == t_ss``).
    """
    starts = {"whole": 0.0, "tc": float(tc), "ss": float(t_ss)}
    starts.update({f"extra{i}": float(s) for i, s in enumerate(extra)})
    windows: dict[str, float] = {}
    roles: dict[str, str] = {}
    for role, s in starts.items():
        if s == 0.0 or s < duration * (1.0 - 1e-9):
            label = window_label(s)
            windows.setdefault(label, s)
            roles[role] = label
    return windows, roles


def episode_metrics(t: np.ndarray, e: np.ndarray, tau_request: np.ndarray, tau_applied: np.ndarray,
                    saturated: np.ndarray, windows: Mapping[str, float], rel_band: float = 0.02,
                    abs_band: float = 1e-3) -> dict[str, np.ndarray]:
    """Every docs/model.md#metrics metric of a batch of full-rate records.

    Sample alignment (control period ``dt``): sample ``k`` is ``t_k``; ``tau_request[k]`` is the request
    held over ``[t_k, t_k+1)`` (the last row starts no interval and is ignored); ``tau_applied[k]`` the
    applied wrench at ``t_k``; ``saturated[k]`` whether a thruster saturated over ``[t_k, t_k+1)``.

    Args:
        t: ``(T+1,)`` sample times. e: ``(n, T+1, 6)`` tracking error (angles wrapped, :func:`tracking_error`).
        tau_request: ``(n, T+1, 6)``. tau_applied: ``(n, T+1, 6)``. saturated: ``(n, T+1)``.
        windows: ``label -> t_start`` (:func:`metric_windows`).

    Returns:
        ``rmse[<window>]`` ``(n, 6)`` per window; ``rmse_position[<window>]``, ``rmse_attitude[<window>]``
        ``(n,)`` (root of the summed per-DOF mean squares of x, y, z / phi, theta, psi);
        ``first_entry``, ``settling`` ``(n, 6)`` and ``settling_max`` ``(n,)``;
        ``effort`` ``(n,)`` = ``∫ ||tau_request||² dt``, ``effort_per_dof`` ``(n, 6)``, ``effort_applied`` ``(n,)``;
        ``chattering`` ``(n, 6)`` (total variation of the request), ``chattering_total`` ``(n,)``,
        ``chattering_applied_total`` ``(n,)``; ``max_abs_tau``, ``max_abs_tau_applied`` ``(n, 6)``;
        ``saturated_fraction`` ``(n,)``.
    """
    out: dict[str, np.ndarray] = {}
    for label, start in windows.items():
        r = rmse(e, t, start)
        out[f"rmse[{label}]"] = r
        out[f"rmse_position[{label}]"] = np.sqrt(np.sum(r[..., :3] ** 2, axis=-1))
        out[f"rmse_attitude[{label}]"] = np.sqrt(np.sum(r[..., 3:] ** 2, axis=-1))
    first, settle = convergence_times(e, t, rel_band=rel_band, abs_band=abs_band)
    out["first_entry"] = first
    out["settling"] = settle
    out["settling_max"] = np.max(settle, axis=-1)  # NaN if any DOF never settles
    tr = tau_request[..., :-1, :]
    out["effort_per_dof"] = control_effort_per_dof(tau_request, t)  # ZOH: last row starts no interval
    out["effort"] = out["effort_per_dof"].sum(axis=-1)
    out["effort_applied"] = control_effort(tau_applied, t)
    out["chattering"] = chattering(tr)
    out["chattering_total"] = out["chattering"].sum(axis=-1)
    out["chattering_applied_total"] = chattering_total(tau_applied)
    out["max_abs_tau"] = max_abs(tr)
    out["max_abs_tau_applied"] = max_abs(tau_applied)
    out["saturated_fraction"] = saturated_fraction(saturated[..., :-1])
    return out


class RunningTrackingMetrics:
    """The tracking metrics of a batch of episodes accumulated step by step (for a training environment, which
    keeps no records): per environment, position / attitude RMSE (:func:`tracking_error`, the root of the summed
    per-DOF mean squares as :func:`episode_metrics`' ``rmse_position`` / ``rmse_attitude``) over the whole
    episode and over the windows ``t >= start`` (:func:`in_window`) of ``windows`` (keys ``pos_rmse_<name>``...),
    the applied effort ``∫ ||tau_applied||² dt`` (``effort``: :func:`episode_metrics`' ``effort_applied``) and the
    requested one ``∫ ||tau_request||² dt`` (``effort_request``: :func:`episode_metrics`' ``effort``), the
    saturated fraction and the step count. :meth:`pop` returns one environment's figures
    and starts it afresh."""

    def __init__(self, n: int, dt: float, windows: Mapping[str, float] | None = None) -> None:
        self.dt = float(dt)
        self.windows = {"": 0.0, **{"_" + k: float(v) for k, v in (windows or {}).items()}}
        self.sums = {w: np.zeros((3, n)) for w in self.windows}  # sum e_p^2, sum e_att^2, samples
        self.effort = np.zeros(n)
        self.effort_request = np.zeros(n)
        self.sat = np.zeros(n)
        self.steps = np.zeros(n, dtype=np.int64)

    def add(self, alive: np.ndarray, eta: np.ndarray, eta_d: np.ndarray, tau_request: np.ndarray,
            tau_applied: np.ndarray, saturated: np.ndarray, t: np.ndarray | float) -> None:
        """One control step of every environment (``alive`` masks those still running): the state ``eta`` after
        the step at time ``t`` (scalar or per environment), the wrench requested and applied over the step."""
        e = tracking_error(eta, eta_d)
        ep2 = np.sum(e[:, :3] ** 2, axis=1)
        ea2 = np.sum(e[:, 3:] ** 2, axis=1)
        for w, start in self.windows.items():
            mask = alive & in_window(np.asarray(t), start)
            acc = self.sums[w]
            acc[0] += np.where(mask, ep2, 0.0)
            acc[1] += np.where(mask, ea2, 0.0)
            acc[2] += mask
        self.effort += np.where(alive, np.sum(np.asarray(tau_applied) ** 2, axis=1) * self.dt, 0.0)
        self.effort_request += np.where(alive, np.sum(np.asarray(tau_request) ** 2, axis=1) * self.dt, 0.0)
        self.sat += np.where(alive, saturated, 0.0)
        self.steps += alive

    def pop(self, i: int) -> dict[str, float]:
        """Environment ``i``'s figures (``nan`` for a window it never reached); its sums restart at zero."""
        k = max(int(self.steps[i]), 1)
        out: dict[str, float] = {}
        for w, acc in self.sums.items():
            kw = acc[2, i]
            out["pos_rmse" + w] = float(np.sqrt(acc[0, i] / kw)) if kw > 0 else math.nan
            out["att_rmse" + w] = float(np.sqrt(acc[1, i] / kw)) if kw > 0 else math.nan
            acc[:, i] = 0.0
        out.update({"effort": float(self.effort[i]), "effort_request": float(self.effort_request[i]),
                    "saturated_fraction": float(self.sat[i] / k), "steps": int(self.steps[i])})
        self.effort[i] = self.effort_request[i] = self.sat[i] = 0.0
        self.steps[i] = 0
        return out

