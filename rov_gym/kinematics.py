"""6-DOF kinematics (Fossen 2021, ch. 2): ``eta_dot = J(eta) nu``, ZYX Euler angles.

All functions are batched: arrays of shape ``(..., 6)`` (or ``(..., 3)``) in,
matching leading shape out. NED earth frame, body frame x forward / y starboard /
z down; ``eta = [x, y, z, phi, theta, psi]``, ``nu = [u, v, w, p, q, r]``.
"""

from __future__ import annotations

import numpy as np

#: |cos(theta)| below this is treated as the Euler-angle singularity (theta = ±pi/2).
SINGULAR_COS_THETA = 1e-6


class KinematicSingularityError(ValueError):
    """Raised when ``T(theta)`` is evaluated at (or too near) ``theta = ±pi/2``."""


def skew(a: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix ``S(a)`` with ``S(a) b = a x b``; ``(..., 3) -> (..., 3, 3)``."""
    a = np.asarray(a, dtype=float)
    S = np.zeros(a.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -a[..., 2], a[..., 1]
    S[..., 1, 0], S[..., 1, 2] = a[..., 2], -a[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -a[..., 1], a[..., 0]
    return S


def ssa(angle: np.ndarray) -> np.ndarray:
    """Smallest signed angle: maps any angle to ``[-pi, pi)`` (Fossen's ``ssa``)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def rotation_matrix(phi: np.ndarray, theta: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """``R = Rz(psi) Ry(theta) Rx(phi)``, body to NED; ``(...) -> (..., 3, 3)``."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    R = np.empty(np.shape(phi) + (3, 3))
    R[..., 0, 0] = cp * ct
    R[..., 0, 1] = -sp * cf + cp * st * sf
    R[..., 0, 2] = sp * sf + cp * cf * st
    R[..., 1, 0] = sp * ct
    R[..., 1, 1] = cp * cf + sf * st * sp
    R[..., 1, 2] = -cp * sf + st * sp * cf
    R[..., 2, 0] = -st
    R[..., 2, 1] = ct * sf
    R[..., 2, 2] = ct * cf
    return R


def _check_cos_theta(ct: np.ndarray) -> None:
    if np.any(np.abs(ct) < SINGULAR_COS_THETA):
        raise KinematicSingularityError(
            "Euler-angle transformation T(theta) is singular: theta is within "
            f"acos({SINGULAR_COS_THETA}) of ±pi/2"
        )


def attitude_transformation(phi: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """``T(phi, theta)`` with ``Theta_dot = T omega``; raises near ``theta = ±pi/2``."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    _check_cos_theta(ct)
    tt = st / ct
    T = np.zeros(np.shape(phi) + (3, 3))
    T[..., 0, 0] = 1.0
    T[..., 0, 1] = sf * tt
    T[..., 0, 2] = cf * tt
    T[..., 1, 1] = cf
    T[..., 1, 2] = -sf
    T[..., 2, 1] = sf / ct
    T[..., 2, 2] = cf / ct
    return T


def jacobian(eta: np.ndarray) -> np.ndarray:
    """``J(eta) = blockdiag(R, T)``; ``(..., 6) -> (..., 6, 6)``."""
    eta = np.asarray(eta, dtype=float)
    J = np.zeros(eta.shape[:-1] + (6, 6))
    J[..., :3, :3] = rotation_matrix(eta[..., 3], eta[..., 4], eta[..., 5])
    J[..., 3:, 3:] = attitude_transformation(eta[..., 3], eta[..., 4])
    return J


def eta_dot(eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """``eta_dot = J(eta) nu``; batched."""
    return np.einsum("...ij,...j->...i", jacobian(eta), np.asarray(nu, dtype=float))


def jacobian_dot_nu(eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Analytic ``J_dot(eta, nu) nu`` (SPEC.md §2): ``R_dot = R S(omega)`` and ``T_dot`` by rows."""
    eta = np.asarray(eta, dtype=float)
    nu = np.asarray(nu, dtype=float)
    phi, theta = eta[..., 3], eta[..., 4]
    v, omega = nu[..., :3], nu[..., 3:]
    R = rotation_matrix(phi, theta, eta[..., 5])
    T = attitude_transformation(phi, theta)
    euler_rate = np.einsum("...ij,...j->...i", T, omega)
    dphi, dtheta = euler_rate[..., 0], euler_rate[..., 1]
    cf, sf = np.cos(phi), np.sin(phi)
    ct, tt = np.cos(theta), np.tan(theta)
    c2 = ct * ct
    Tdot = np.zeros(phi.shape + (3, 3))
    Tdot[..., 0, 1] = dphi * cf * tt + dtheta * sf / c2
    Tdot[..., 0, 2] = -dphi * sf * tt + dtheta * cf / c2
    Tdot[..., 1, 1] = -dphi * sf
    Tdot[..., 1, 2] = -dphi * cf
    Tdot[..., 2, 1] = (dphi * cf + dtheta * sf * tt) / ct
    Tdot[..., 2, 2] = (-dphi * sf + dtheta * cf * tt) / ct
    out = np.empty(eta.shape)
    out[..., :3] = np.einsum("...ij,...j->...i", R, np.cross(omega, v))  # R S(omega) v
    out[..., 3:] = np.einsum("...ij,...j->...i", Tdot, omega)
    return out


def solve_jacobian(eta: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``J(eta)^{-1} x`` without inverting ``T`` by hand: ``R^T`` for the linear part, a solve for ``T``."""
    eta = np.asarray(eta, dtype=float)
    x = np.asarray(x, dtype=float)
    R = rotation_matrix(eta[..., 3], eta[..., 4], eta[..., 5])
    T = attitude_transformation(eta[..., 3], eta[..., 4])
    out = np.empty(np.broadcast_shapes(eta.shape, x.shape))
    out[..., :3] = np.einsum("...ji,...j->...i", R, x[..., :3])
    out[..., 3:] = np.linalg.solve(T, x[..., 3:, None])[..., 0]
    return out
