"""Public dynamics API: the batched Fossen equations of motion of the simulator.

``state_derivative(eta, nu, tau, *, params=None, current_ned=None) -> (eta_dot, nu_dot)``
accepts any leading batch shape ``(..., 6)`` and evaluates the compiled kernel that the
environment integrates; ``state_derivative_reference`` assembles the same equations from
the textbook matrices of :mod:`rov_gym.kinetics` (slow, for checking). The equations live
in :mod:`rov_gym.kinetics` and :mod:`rov_gym._kernels`; this module only names them.
"""

from rov_gym.kinematics import jacobian, jacobian_dot_nu, solve_jacobian
from rov_gym.kinetics import (
    added_mass_coriolis,
    coriolis_matrix,
    damping_matrix,
    kinetic_energy,
    restoring_forces,
    rigid_body_coriolis,
    state_derivative,
    state_derivative_reference,
)

__all__ = [
    "added_mass_coriolis", "coriolis_matrix", "damping_matrix", "jacobian", "jacobian_dot_nu", "kinetic_energy",
    "restoring_forces", "rigid_body_coriolis", "solve_jacobian", "state_derivative", "state_derivative_reference",
]
