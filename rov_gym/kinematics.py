"""6-DOF kinematics (Fossen 2021, ch. 2): ``eta_dot = J(eta) nu``, ZYX Euler angles.

All functions are batched: arrays of shape ``(..., 6)`` (or ``(..., 3)``) in,
matching leading shape out. NED earth frame, body frame x forward / y starboard /
z down; ``eta = [x, y, z, phi, theta, psi]``, ``nu = [u, v, w, p, q, r]``.
"""

from __future__ import annotations

import numpy as np

from rov_gym import _kernels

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
    if (np.abs(ct) < SINGULAR_COS_THETA).any():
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


def _rows(*arrays: np.ndarray) -> tuple[tuple[int, ...], list[np.ndarray]]:
    """Broadcast ``(..., 6)`` arrays to one leading shape and flatten them to C-contiguous rows."""
    arrs = [np.asarray(a, dtype=float) for a in arrays]
    for a in arrs:
        if a.shape[-1:] != (6,):
            raise ValueError(f"expected arrays of shape (..., 6), got {a.shape}")
    shape = arrs[0].shape
    if all(a.shape == shape for a in arrs):  # the common case, without broadcasting's overhead
        return shape, [np.ascontiguousarray(a.reshape(-1, 6)) for a in arrs]
    shape = np.broadcast_shapes(*(a.shape for a in arrs))
    n = int(np.prod(shape[:-1], dtype=np.int64))
    return shape, [np.ascontiguousarray(np.broadcast_to(a, shape).reshape(n, 6)) for a in arrs]


def kinematic_terms(eta: np.ndarray, nu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(J(eta) nu, J_dot(eta, nu) nu)`` in one compiled pass (what every controller needs); batched."""
    shape, (e, v) = _rows(eta, nu)
    _check_cos_theta(np.cos(e[:, 4]))
    out1, out2 = np.empty_like(e), np.empty_like(e)
    _kernels.kinematic_terms(e, v, out1, out2)
    return out1.reshape(shape), out2.reshape(shape)


def eta_dot(eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """``eta_dot = J(eta) nu``; batched."""
    return kinematic_terms(eta, nu)[0]


def jacobian_dot_nu(eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Analytic ``J_dot(eta, nu) nu`` (docs/model.md#kinematics): ``R_dot = R S(omega)``, ``T_dot`` by rows; batched."""
    return kinematic_terms(eta, nu)[1]


def solve_jacobian(eta: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``J(eta)^{-1} x`` without inverting ``T``: ``R^T`` for the linear part, a structured solve for ``T``."""
    shape, (e, v) = _rows(eta, x)
    _check_cos_theta(np.cos(e[:, 4]))
    out = np.empty_like(e)
    _kernels.solve_jacobian_rows(e, v, out)
    return out.reshape(shape)


# Compiled (numba) row functions, for other compiled code such as the controllers' kernels
# (agents/_kernels.py): one row ``(6,)`` at a time, from the sines and cosines of the pose.
#: ``attitude_trig(eta, trig)``: ``trig = [cos phi, sin phi, cos theta, sin theta, cos psi, sin psi]``.
attitude_trig = _kernels.attitude_trig
#: ``kinematic_terms_row(trig, nu, eta_dot_out, jdot_nu_out)``: :func:`kinematic_terms` of one row.
kinematic_terms_row = _kernels.kinematic_terms_row
#: ``solve_jacobian_row(trig, x, out)``: :func:`solve_jacobian` of one row.
solve_jacobian_row = _kernels.solve_jacobian_row
#: ``ssa_scalar(angle)``: :func:`ssa` of one angle, bit for bit.
ssa_scalar = _kernels.ssa_scalar
