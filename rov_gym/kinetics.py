"""6-DOF kinetics (Fossen 2021, ch. 6-8), one function per textbook equation.

    M_RB nu_dot + C_RB(nu) nu + M_A nu_r_dot + C_A(nu_r) nu_r + D(nu_r) nu_r + g(eta) = tau

The matrix forms here are the reference (and what the controllers' nominal model
reuses); the simulator integrates the same equations in product form in
:mod:`rov_gym._kernels`, and :func:`state_derivative` exposes that compiled form,
batched over any leading shape. Tests check the two agree.
"""

from __future__ import annotations

import numpy as np

from rov_gym import _kernels
from rov_gym.kinematics import jacobian, rotation_matrix, skew
from rov_gym.params import VehicleParams, as_vehicle


def coriolis_matrix(mass_matrix: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Coriolis-centripetal matrix of a symmetric 6x6 mass matrix (Fossen eq. 3.46, 6.43).

    ``C(nu) = [[0, -S(M11 nu1 + M12 nu2)], [-S(M11 nu1 + M12 nu2), -S(M21 nu1 + M22 nu2)]]``.
    ``mass_matrix`` is ``(6, 6)``; ``nu`` is ``(..., 6)``; returns ``(..., 6, 6)``, skew-symmetric.
    """
    M = np.asarray(mass_matrix, dtype=float)
    nu = np.asarray(nu, dtype=float)
    nu1, nu2 = nu[..., :3], nu[..., 3:]
    a = nu1 @ M[:3, :3].T + nu2 @ M[:3, 3:].T
    b = nu1 @ M[3:, :3].T + nu2 @ M[3:, 3:].T
    C = np.zeros(nu.shape[:-1] + (6, 6))
    C[..., :3, 3:] = -skew(a)
    C[..., 3:, :3] = -skew(a)
    C[..., 3:, 3:] = -skew(b)
    return C


def coriolis_force(mass_matrix: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """``C(nu) nu`` for a symmetric 6x6 mass matrix, in product form (compiled); ``(..., 6) -> (..., 6)``.

    Equal to ``coriolis_matrix(mass_matrix, nu) @ nu`` (tested), without building the matrix.
    """
    nu = np.asarray(nu, dtype=float)
    if nu.shape[-1:] != (6,):
        raise ValueError(f"nu must have shape (..., 6), got {nu.shape}")
    rows = np.ascontiguousarray(nu.reshape(-1, 6))
    out = np.empty_like(rows)
    _kernels.coriolis_force_rows(np.ascontiguousarray(mass_matrix, dtype=float), rows, out)
    return out.reshape(nu.shape)


#: ``coriolis_force_row(mass_matrix, nu, out)``: :func:`coriolis_force` of one row, compiled (numba), for
#: other compiled code (the controllers' kernels).
coriolis_force_row = _kernels.coriolis_force_row
#: ``restoring_force_row(trig, weight, buoyancy, r_g, r_b, out)``: :func:`restoring_forces` of one row,
#: compiled, from :data:`rov_gym.kinematics.attitude_trig` of the pose.
restoring_force_row = _kernels.restoring_force_row


def rigid_body_coriolis(params: VehicleParams, nu: np.ndarray) -> np.ndarray:
    """``C_RB(nu)`` from ``M_RB``."""
    return coriolis_matrix(params.rigid_body_mass_matrix, nu)


def added_mass_coriolis(params: VehicleParams, nu_r: np.ndarray) -> np.ndarray:
    """``C_A(nu_r)`` from ``M_A`` and the relative velocity."""
    return coriolis_matrix(params.added_mass_matrix, nu_r)


def damping_matrix(params: VehicleParams, nu_r: np.ndarray) -> np.ndarray:
    """``D(nu_r) = diag(D_lin) + diag(D_quad * |nu_r|)``; ``(..., 6) -> (..., 6, 6)``."""
    d = params.linear_damping + params.quadratic_damping * np.abs(np.asarray(nu_r, dtype=float))
    return d[..., :, None] * np.eye(6)


def restoring_forces(params: VehicleParams, eta: np.ndarray) -> np.ndarray:
    """Gravity and buoyancy ``g(eta)`` (Fossen's ``gvect``, eq. 4.6); ``(..., 6) -> (..., 6)``."""
    eta = np.asarray(eta, dtype=float)
    phi, theta = eta[..., 3], eta[..., 4]
    W, B = params.weight, params.buoyancy
    xg, yg, zg = params.r_g
    xb, yb, zb = params.r_b
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    g = np.empty(eta.shape)
    g[..., 0] = (W - B) * st
    g[..., 1] = -(W - B) * ct * sf
    g[..., 2] = -(W - B) * ct * cf
    g[..., 3] = -(yg * W - yb * B) * ct * cf + (zg * W - zb * B) * ct * sf
    g[..., 4] = (zg * W - zb * B) * st + (xg * W - xb * B) * ct * cf
    g[..., 5] = -(xg * W - xb * B) * ct * sf - (yg * W - yb * B) * st
    return g


def relative_velocity(eta: np.ndarray, nu: np.ndarray, current_ned: np.ndarray | None) -> np.ndarray:
    """``nu_r = nu - [R^T v_c^n; 0]``."""
    nu = np.asarray(nu, dtype=float)
    if current_ned is None:
        return nu.copy()
    eta = np.asarray(eta, dtype=float)
    R = rotation_matrix(eta[..., 3], eta[..., 4], eta[..., 5])
    vc_b = np.einsum("...ji,...j->...i", R, np.broadcast_to(current_ned, eta.shape[:-1] + (3,)))
    out = nu.copy()
    out[..., :3] -= vc_b
    return out


def kinetic_energy(params: VehicleParams, nu: np.ndarray) -> np.ndarray:
    """``E = 1/2 nu^T (M_RB + M_A) nu``; batched."""
    nu = np.asarray(nu, dtype=float)
    return 0.5 * np.einsum("...i,ij,...j->...", nu, params.mass_matrix, nu)


def pack_params(params: VehicleParams) -> np.ndarray:
    """Pack one vehicle into the kernel's parameter row (layout in :mod:`rov_gym._kernels`)."""
    row = np.empty(_kernels.PARAM_SIZE)
    row[_kernels.P_MASS] = params.mass
    row[_kernels.P_WEIGHT] = params.weight
    row[_kernels.P_BUOYANCY] = params.buoyancy
    row[_kernels.P_RG] = params.r_g
    row[_kernels.P_RB] = params.r_b
    row[_kernels.P_IO] = params.inertia_about_origin.ravel()
    row[_kernels.P_MA] = params.added_mass
    row[_kernels.P_DLIN] = params.linear_damping
    row[_kernels.P_DQUAD] = params.quadratic_damping
    row[_kernels.P_MINV] = np.linalg.inv(params.mass_matrix).ravel()
    return row


_EYE6 = np.eye(6)
_EMPTY2 = np.zeros((0, 0))
_EMPTY1 = np.zeros(0)


def state_derivative(
    eta: np.ndarray,
    nu: np.ndarray,
    tau: np.ndarray,
    *,
    params: VehicleParams | str | None = None,
    current_ned: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``(eta_dot, nu_dot)`` of the Fossen model for a body wrench ``tau``.

    Args:
        eta: Pose ``(..., 6)`` ``[x, y, z, phi, theta, psi]`` (NED, ZYX Euler).
        nu: Body velocity ``(..., 6)`` ``[u, v, w, p, q, r]``.
        tau: Body wrench ``(..., 6)`` ``[X, Y, Z, K, M, N]`` applied by the actuators.
        params: Vehicle parameters or a bundled vehicle name (default ``"bluerov2"``).
        current_ned: Ocean current ``(3,)`` or ``(..., 3)`` in NED (m/s), constant in NED.

    Returns:
        ``eta_dot`` and ``nu_dot``, each of the broadcast leading shape ``+ (6,)``.
    """
    vehicle = as_vehicle(params)
    eta, nu, tau = (np.asarray(a, dtype=float) for a in (eta, nu, tau))
    for name, arr in (("eta", eta), ("nu", nu), ("tau", tau)):
        if arr.shape[-1:] != (6,):
            raise ValueError(f"{name} must have shape (..., 6), got {arr.shape}")
    shape = np.broadcast_shapes(eta.shape, nu.shape, tau.shape)
    lead = shape[:-1]
    n = int(np.prod(lead)) if lead else 1
    state = np.empty((n, 12))
    state[:, :6] = np.broadcast_to(eta, shape).reshape(n, 6)
    state[:, 6:] = np.broadcast_to(nu, shape).reshape(n, 6)
    u = np.ascontiguousarray(np.broadcast_to(tau, shape).reshape(n, 6))
    cur = np.zeros(3) if current_ned is None else np.asarray(current_ned, dtype=float)
    fluid = np.zeros((n, _kernels.CURRENT_SIZE))  # velocity; no fluid acceleration
    fluid[:, _kernels.CUR_VELOCITY:_kernels.CUR_VELOCITY + 3] = np.broadcast_to(cur, lead + (3,)).reshape(n, 3)
    prm = np.ascontiguousarray(np.broadcast_to(pack_params(vehicle), (n, _kernels.PARAM_SIZE)))
    out = np.empty_like(state)
    _kernels.derivative_batch(state, u, prm, fluid, _EYE6, _EMPTY2, _EMPTY1, _EMPTY1, 1.0, 0, out)
    return out[:, :6].reshape(shape), out[:, 6:].reshape(shape)


def state_derivative_reference(
    eta: np.ndarray,
    nu: np.ndarray,
    tau: np.ndarray,
    *,
    params: VehicleParams | str | None = None,
    current_ned: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The same derivative assembled from the textbook matrices (slow; for tests and reading).

    ``nu_dot = M^-1 (tau - C_RB nu - C_A nu_r - D nu_r - g + M_A [nu_c_dot; 0])``.
    """
    vehicle = as_vehicle(params)
    eta, nu, tau = (np.asarray(a, dtype=float) for a in (eta, nu, tau))
    nu_r = relative_velocity(eta, nu, current_ned)
    rhs = (tau
           - np.einsum("...ij,...j->...i", rigid_body_coriolis(vehicle, nu), nu)
           - np.einsum("...ij,...j->...i", added_mass_coriolis(vehicle, nu_r), nu_r)
           - np.einsum("...ij,...j->...i", damping_matrix(vehicle, nu_r), nu_r)
           - restoring_forces(vehicle, eta))
    if current_ned is not None:
        nu_c = nu - nu_r
        nu_c_dot = np.zeros_like(nu)
        nu_c_dot[..., :3] = -np.cross(nu[..., 3:], nu_c[..., :3])
        rhs = rhs + nu_c_dot @ vehicle.added_mass_matrix.T
    nu_dot = np.linalg.solve(vehicle.mass_matrix, rhs[..., None])[..., 0]
    eta_dot = np.einsum("...ij,...j->...i", jacobian(eta), nu)
    return eta_dot, nu_dot
