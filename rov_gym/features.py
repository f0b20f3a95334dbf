"""Tracking-error features of ``ROVTrack-v0`` observations, in the body frame (one place; the residual
learner's features and :class:`rov_gym.wrappers.TrackingFeatures` use them).

``R`` is the body-to-NED rotation and ``T`` the Euler-rate matrix; ``T^-1`` maps Euler rates to body rates and
is never singular. :func:`tracking_features` gives :data:`TRACKING_FEATURE_DIM` = 27 values:

====== ===================================================================== ==================
slice  feature                                                               map (default scale)
====== ===================================================================== ==================
0:3    position error ``R^T (p - p_d)``                                      symlog, 0.05 m
3:6    attitude error ``T^-1 ssa(Theta - Theta_d)``                          symlog, 0.02 rad
6:9    linear velocity error ``v - R^T p_d_dot``                             symlog, 0.05 m/s
9:12   angular velocity error ``omega - T^-1 Theta_d_dot``                   symlog, 0.05 rad/s
12:15  reference velocity ``R^T p_d_dot`` (feed-forward)                     symlog, 0.1 m/s
15:18  reference angular velocity ``T^-1 Theta_d_dot``                       symlog, 0.1 rad/s
18:21  reference acceleration ``R^T p_d_ddot``                               symlog, 0.01 m/s^2
21:24  reference angular acceleration ``T^-1 Theta_d_ddot``                  symlog, 0.01 rad/s^2
24:27  gravity direction in the body frame ``R^T e_z``                       as is
====== ===================================================================== ==================

``symlog(x; s) = sign(x) log(1 + |x| / s)``: linear below the scale ``s``, logarithmic above, so that errors
from a millimetre to metres stay O(1). Nothing in them depends on where the path is or on the time, so a
policy that sees them meets the same inputs on a 40 s episode as on a 4 s one.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from rov_gym.kinematics import rotation_matrix, ssa
from rov_gym.spaces import OBS_DIM, split_observation

TRACKING_FEATURE_DIM = 27
#: The symlog scales of :func:`tracking_features`, by keyword, with their defaults.
TRACKING_SCALES: dict[str, float] = {
    "pos_scale": 0.05, "att_scale": 0.02, "lin_vel_scale": 0.05, "ang_vel_scale": 0.05,
    "ref_lin_vel_scale": 0.1, "ref_ang_vel_scale": 0.1, "ref_lin_acc_scale": 0.01, "ref_ang_acc_scale": 0.01,
}


def symlog(x: np.ndarray, scale: float) -> np.ndarray:
    """``sign(x) log(1 + |x| / scale)``."""
    return np.sign(x) * np.log1p(np.abs(x) / scale)


def rotate_in(R: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``R^T x`` for batches ``(n, 3, 3)``, ``(n, 3)``."""
    return np.einsum("nji,nj->ni", R, x)


def euler_rate_to_body(phi: np.ndarray, theta: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``T(phi, theta)^-1 x``: ``[[1, 0, -s_theta], [0, c_phi, c_theta s_phi], [0, -s_phi, c_theta c_phi]] x``."""
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    return np.stack([x[:, 0] - st * x[:, 2], cf * x[:, 1] + ct * sf * x[:, 2], -sf * x[:, 1] + ct * cf * x[:, 2]],
                    axis=-1)


def tracking_scales(**scales: float) -> dict[str, float]:
    """All of :data:`TRACKING_SCALES`, with the given ones changed (each finite and > 0).

    Raises:
        ValueError: an unknown or non-positive scale.
    """
    unknown = sorted(set(scales) - set(TRACKING_SCALES))
    if unknown:
        raise ValueError(f"unknown feature scale(s) {unknown}; valid: {sorted(TRACKING_SCALES)}")
    s = {**TRACKING_SCALES, **{k: float(v) for k, v in scales.items()}}
    bad = {k: v for k, v in s.items() if not (np.isfinite(v) and v > 0)}
    if bad:
        raise ValueError(f"feature scales must be finite and > 0, got {bad}")
    return s


def tracking_features(observation: np.ndarray, scales: Mapping[str, float] = TRACKING_SCALES) -> np.ndarray:
    """The features of the module docstring from observations ``(n, 31)``: ``float64`` ``(n, 27)``.

    ``scales``: every one of :data:`TRACKING_SCALES`, checked (:func:`tracking_scales` builds them; this
    function runs on every step and does not check them again).

    Raises:
        ValueError: an observation whose last dimension is not 31.
    """
    s = scales
    obs = np.asarray(observation, dtype=float)
    if obs.ndim != 2 or obs.shape[-1] != OBS_DIM:
        raise ValueError(f"observation must have shape (n, {OBS_DIM}), got {np.shape(observation)}")
    parts = split_observation(obs)
    eta, nu = parts["eta"], parts["nu"]
    eta_d, eta_d_dot, eta_d_ddot = parts["eta_d"], parts["eta_d_dot"], parts["eta_d_ddot"]
    phi, theta, psi = eta[:, 3], eta[:, 4], eta[:, 5]
    R = rotation_matrix(phi, theta, psi)
    e_att = ssa(eta[:, 3:] - eta_d[:, 3:])
    v_d = rotate_in(R, eta_d_dot[:, :3])
    w_d = euler_rate_to_body(phi, theta, eta_d_dot[:, 3:])
    out = np.empty((obs.shape[0], TRACKING_FEATURE_DIM))
    out[:, 0:3] = symlog(rotate_in(R, eta[:, :3] - eta_d[:, :3]), s["pos_scale"])
    out[:, 3:6] = symlog(euler_rate_to_body(phi, theta, e_att), s["att_scale"])
    out[:, 6:9] = symlog(nu[:, :3] - v_d, s["lin_vel_scale"])
    out[:, 9:12] = symlog(nu[:, 3:] - w_d, s["ang_vel_scale"])
    out[:, 12:15] = symlog(v_d, s["ref_lin_vel_scale"])
    out[:, 15:18] = symlog(w_d, s["ref_ang_vel_scale"])
    out[:, 18:21] = symlog(rotate_in(R, eta_d_ddot[:, :3]), s["ref_lin_acc_scale"])
    out[:, 21:24] = symlog(euler_rate_to_body(phi, theta, eta_d_ddot[:, 3:]), s["ref_ang_acc_scale"])
    out[:, 24:27] = R[:, 2, :]  # R^T e_z: the third row of R
    return out


__all__ = ["TRACKING_FEATURE_DIM", "TRACKING_SCALES", "euler_rate_to_body", "rotate_in", "symlog",
           "tracking_features", "tracking_scales"]
