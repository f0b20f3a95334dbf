"""Observation layout of ``ROVTrack-v0`` (one place; env, controllers and tests use it).

The observation is a flat ``float64`` vector of ``OBS_DIM = 31`` values:

=========  ==========  ==============================================================
slice      name        meaning
=========  ==========  ==============================================================
0:6        eta         measured pose ``[x, y, z, phi, theta, psi]`` (m, rad; NED, ZYX;
                       Euler angles continuous, not wrapped)
6:12       nu          measured body velocity ``[u, v, w, p, q, r]`` (m/s, rad/s)
12:18      eta_d       reference pose
18:24      eta_d_dot   reference pose rate
24:30      eta_d_ddot  reference pose acceleration
30         t           time since the episode start (s)
=========  ==========  ==============================================================

Measurements carry sensor noise where the scenario has any; the true state is in
``info["eta"]`` / ``info["nu"]``.
"""

from __future__ import annotations

import numpy as np

OBS_SLICES: dict[str, slice] = {
    "eta": slice(0, 6),
    "nu": slice(6, 12),
    "eta_d": slice(12, 18),
    "eta_d_dot": slice(18, 24),
    "eta_d_ddot": slice(24, 30),
    "t": slice(30, 31),
}
OBS_DIM = 31
#: Start of each part of the observation (the integer form of :data:`OBS_SLICES`, for compiled code).
OBS_ETA, OBS_NU, OBS_ETA_D, OBS_T = 0, 6, 12, 30
#: Values of the reference ``[eta_d, eta_d_dot, eta_d_ddot]`` in the observation (from ``OBS_ETA_D``).
OBS_REF_SIZE = 18
DOF_NAMES = ("x", "y", "z", "phi", "theta", "psi")
WRENCH_NAMES = ("X", "Y", "Z", "K", "M", "N")


def split_observation(obs: np.ndarray) -> dict[str, np.ndarray]:
    """Views of a single ``(31,)`` or batched ``(..., 31)`` observation by name (``t`` has shape ``(...,)``)."""
    obs = np.asarray(obs)
    if obs.shape[-1] != OBS_DIM:
        raise ValueError(f"observation must have last dimension {OBS_DIM}, got shape {obs.shape}")
    parts = {k: obs[..., s] for k, s in OBS_SLICES.items()}
    parts["t"] = parts["t"][..., 0]
    return parts


def build_observation(eta: np.ndarray, nu: np.ndarray, eta_d: np.ndarray, eta_d_dot: np.ndarray,
                      eta_d_ddot: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Assemble a batched observation ``(N, 31)`` from its parts."""
    return np.concatenate([eta, nu, eta_d, eta_d_dot, eta_d_ddot, np.asarray(t, dtype=float)[..., None]], axis=-1)
