"""The controllers' nominal model of the vehicle (docs/model.md#nominal-model), built once from :class:`VehicleParams`.

    M_o nu_dot + C_o(nu) nu + D_o(nu) nu = tau

* ``M_o = diag(M_RB + M_A)``: the diagonal of the vehicle's mass matrix. The CG coupling
  ``-m S(r_g)`` (and any other off-diagonal term) is dropped; the diagonal keeps the inertia about
  the origin, so with Wu's offset ``r_g = (0, 0, 0.02)`` m the roll and pitch entries include the
  parallel-axis term ``m z_g^2`` (0.0046 kg m^2 for ``bluerov2``).
* ``C_o(nu)``: Fossen's Coriolis formula (:func:`rov_gym.kinetics.coriolis_matrix`) applied to ``M_o``.
* ``D_o(nu) = diag(D_lin + D_quad * |nu|)`` on the body velocity (the controllers know no current).
* No restoring forces ``g(eta)`` and no current: everything else is the lumped uncertainty ``Delta``.

``include_restoring=True`` is a named variant **beyond the paper**: it adds the vehicle's ``g(eta)``
(:func:`rov_gym.kinetics.restoring_forces`) to the model, so that the controllers cancel it.
"""

from __future__ import annotations

import numpy as np

from agents import _kernels
from rov_gym.kinematics import solve_jacobian
from rov_gym.kinetics import coriolis_force, coriolis_matrix, restoring_forces
from rov_gym.params import VehicleParams, as_vehicle


class NominalModel:
    """The nominal model ``M_o nu_dot + C_o(nu) nu + D_o(nu) nu (+ g(eta)) = tau``.

    Args:
        vehicle: Vehicle parameters, or a bundled vehicle name (default ``"bluerov2"``).
        include_restoring: Add the vehicle's restoring forces ``g(eta)`` (a variant beyond the paper).

    Attributes:
        vehicle: The parameters the model was built from.
        mass_diagonal: ``diag(M_o)``, shape ``(6,)``.
        mass_matrix: ``M_o``, shape ``(6, 6)``, diagonal.
        linear_damping, quadratic_damping: ``D_lin``, ``D_quad`` (6,).
        include_restoring: Whether ``g(eta)`` is part of the model.
    """

    def __init__(self, vehicle: VehicleParams | str | None = None, *, include_restoring: bool = False) -> None:
        self.vehicle = as_vehicle(vehicle)
        self.mass_diagonal = np.diag(self.vehicle.mass_matrix).copy()
        self.mass_matrix = np.diag(self.mass_diagonal)
        self.linear_damping = self.vehicle.linear_damping.copy()
        self.quadratic_damping = self.vehicle.quadratic_damping.copy()
        self.include_restoring = bool(include_restoring)
        for arr in (self.mass_diagonal, self.mass_matrix, self.linear_damping, self.quadratic_damping):
            arr.setflags(write=False)
        v = self.vehicle
        #: The model packed for the compiled controllers (layout ``M_*`` in :mod:`agents._kernels`).
        self.packed = np.concatenate([self.mass_diagonal, self.linear_damping, self.quadratic_damping,
                                      [v.weight, v.buoyancy], v.r_g, v.r_b, [float(self.include_restoring)]])
        assert self.packed.shape == (_kernels.MODEL_SIZE,)

    def __repr__(self) -> str:
        extra = ", include_restoring=True" if self.include_restoring else ""
        return f"NominalModel({self.vehicle.name!r}{extra})"

    def coriolis_matrix(self, nu: np.ndarray) -> np.ndarray:
        """``C_o(nu)``, Fossen's formula on ``M_o``; ``(..., 6) -> (..., 6, 6)``."""
        return coriolis_matrix(self.mass_matrix, nu)

    def coriolis_force(self, nu: np.ndarray) -> np.ndarray:
        """``C_o(nu) nu``; ``(..., 6) -> (..., 6)``."""
        return coriolis_force(self.mass_matrix, nu)

    def damping_force(self, nu: np.ndarray) -> np.ndarray:
        """``D_o(nu) nu = (D_lin + D_quad * |nu|) * nu``; ``(..., 6) -> (..., 6)``."""
        nu = np.asarray(nu, dtype=float)
        return (self.linear_damping + self.quadratic_damping * np.abs(nu)) * nu

    def restoring_force(self, eta: np.ndarray) -> np.ndarray:
        """``g(eta)`` of the vehicle if ``include_restoring``, else zeros; ``(..., 6) -> (..., 6)``."""
        eta = np.asarray(eta, dtype=float)
        if not self.include_restoring:
            return np.zeros(eta.shape)
        return restoring_forces(self.vehicle, eta)

    def bias_force(self, eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
        """Everything but inertia: ``C_o(nu) nu + D_o(nu) nu (+ g(eta))``; ``(..., 6)``."""
        out = self.coriolis_force(nu) + self.damping_force(nu)
        if self.include_restoring:
            out = out + self.restoring_force(eta)
        return out

    def body_acceleration(self, eta: np.ndarray, nu: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Forward dynamics of the nominal model: ``nu_dot = M_o^{-1} (tau - C_o nu - D_o nu (- g))``."""
        return (np.asarray(tau, dtype=float) - self.bias_force(eta, nu)) / self.mass_diagonal

    def wrench_for_pose_acceleration(self, eta: np.ndarray, nu: np.ndarray, eta_ddot: np.ndarray,
                                     jdot_nu: np.ndarray) -> np.ndarray:
        """The wrench that gives ``eta_ddot`` on the nominal model (computed torque).

        ``tau = C_o nu + D_o nu (+ g) + M_o J^{-1} (eta_ddot - J_dot nu)``, i.e.
        ``Xi^{-1} = M_o J^{-1}`` applied by a solve (:func:`rov_gym.kinematics.solve_jacobian`),
        never an explicit inverse of ``T``.

        Args:
            eta, nu: Pose and body velocity ``(..., 6)``.
            eta_ddot: Desired pose acceleration ``(..., 6)`` (earth-fixed, Euler-angle rates).
            jdot_nu: ``J_dot(eta, nu) nu`` ``(..., 6)`` (:func:`rov_gym.kinematics.jacobian_dot_nu`).
        """
        nu_dot = solve_jacobian(eta, np.asarray(eta_ddot, dtype=float) - jdot_nu)
        return self.bias_force(eta, nu) + self.mass_diagonal * nu_dot
