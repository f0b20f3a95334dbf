"""Compiled (numba) control laws of M1-M4: one call computes a whole batch's wrench and action.

The NumPy implementations in :mod:`agents.smc`, :mod:`agents.nftsmc` and :mod:`agents.m4` are the
readable reference, one function per equation; this module is the same arithmetic written out per
environment and per DOF, so that a ``predict`` is one compiled call instead of some forty NumPy ones
(tested equal to the reference, M4's adaptive weights included, over closed-loop runs).

The kinematic terms, the ``J^{-1}`` solve, the Coriolis and restoring forces are the compiled row
functions of :mod:`rov_gym.kinematics` / :mod:`rov_gym.kinetics` (one implementation). Every row is
computed on its own and in the same order whatever the batch, so a row's result does not depend on
the batch size or on the serial/threaded kernel (strict IEEE, as the simulator's kernel).

Packed arguments (built by the controllers, :meth:`agents.base.Controller._compiled_arguments`):

* ``model`` (:data:`MODEL_SIZE`): the nominal model, layout ``M_*`` below.
* ``gains`` ``(G, 6)``: per-DOF gains, one row each, in the order of :data:`GAIN_ROWS` for the law.
* ``scalars``: M4's scalar parameters, order :data:`M4_SCALARS`.
* ``modulation`` ``(n, 4, 6)`` or ``(0, 4, 6)`` (none): M4's per-environment, per-DOF
  parameter multipliers of :meth:`agents.m4.PredefinedTimeFuzzySMC.set_modulation`, rows :data:`MODULATION_NAMES`.
  Absent, the law runs exactly as without it; the identity rows ``(1, 0, 1, 1)`` give the same bits.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from rov_gym.kernel_cache import VEHICLE_KERNELS_SOURCE, drop_stale_cache
from rov_gym.kinematics import (
    SINGULAR_COS_THETA,
    attitude_trig,
    kinematic_terms_row,
    solve_jacobian_row,
    ssa_scalar,
)
from rov_gym.kinetics import coriolis_force_row, restoring_force_row
from rov_gym.spaces import DOF_NAMES, OBS_SLICES

drop_stale_cache(__file__, [VEHICLE_KERNELS_SOURCE])  # it inlines the vehicle kernels' kinematics

# Strict IEEE, as rov_gym's kernels: results independent of batching and threading.
_JIT = dict(nogil=True, cache=True, fastmath=False, error_model="numpy")

#: Control laws.
LAW_SMC, LAW_NFTSMC, LAW_PT_NFTSMC, LAW_M4 = 1, 2, 3, 4
#: Per-DOF gain rows of each law (the order of ``gains``).
GAIN_ROWS = {
    LAW_SMC: ("k10", "k11", "k12", "boundary_width"),
    LAW_NFTSMC: ("w", "b", "p", "q", "k21", "k22", "boundary_width"),
    LAW_PT_NFTSMC: ("w", "b", "p", "q", "cv_over_tc", "k31", "k32", "p32_exponent", "q32_exponent"),
    LAW_M4: ("phibar_plus_chi", "dt_gamma", "leakage", "boundary_width"),
}
#: M4's scalar parameters (the order of ``scalars``).
M4_SCALARS = ("surface_gain", "reaching_gain", "sigma1", "sigma21", "sigma22", "sigma3", "alpha", "width",
              "use_leakage")
#: M4's online modulation rows (the order of ``modulation``): adaptation-rate scale, added leakage, surface-gain
#: scale, reaching-gain scale; identity ``MODULATION_IDENTITY``.
MODULATION_NAMES = ("gamma_scale", "leakage", "surface_scale", "reaching_scale")
MODULATION_IDENTITY = (1.0, 0.0, 1.0, 1.0)
MOD_GAMMA, MOD_LEAKAGE, MOD_SURFACE, MOD_REACHING = 0, 1, 2, 3
#: Switching functions (:data:`agents.base.SWITCHING_FUNCTIONS`) and M4's rule structures.
SWITCH_SIGN, SWITCH_BOUNDARY = 0, 1
RULES_JOINT, RULES_PER_DOF = 0, 1

# Layout of the packed nominal model.
M_MASS, M_DLIN, M_DQUAD = 0, 6, 12
M_WEIGHT, M_BUOYANCY, M_RG, M_RB, M_RESTORING = 18, 19, 20, 23, 26
MODEL_SIZE = 27

# Layout of an observation row (rov_gym.spaces.OBS_SLICES).
O_ETA, O_NU, O_ETA_D, O_ETA_D_DOT, O_ETA_D_DDOT = (OBS_SLICES[k].start for k in
                                                    ("eta", "nu", "eta_d", "eta_d_dot", "eta_d_ddot"))
#: The pitch angle's entry (the Euler-angle singularity at cos(theta) = 0).
O_THETA = O_ETA + DOF_NAMES.index("theta")


def _rows(law: int, names: tuple[str, ...]) -> tuple[int, ...]:
    """The indices of the gain rows ``names`` in ``GAIN_ROWS[law]``."""
    return tuple(GAIN_ROWS[law].index(n) for n in names)


# Gain rows of each law (GAIN_ROWS), and M4's scalars (M4_SCALARS).
SMC_K10, SMC_K11, SMC_K12, SMC_WIDTH = _rows(LAW_SMC, ("k10", "k11", "k12", "boundary_width"))
TS_W, TS_B, TS_P, TS_Q = _rows(LAW_NFTSMC, ("w", "b", "p", "q"))
assert (TS_W, TS_B, TS_P, TS_Q) == _rows(LAW_PT_NFTSMC, ("w", "b", "p", "q"))  # M2 and M3 share the surface
NFT_K21, NFT_K22, NFT_WIDTH = _rows(LAW_NFTSMC, ("k21", "k22", "boundary_width"))
PT_CV_OVER_TC, PT_K31, PT_K32, PT_P_EXPONENT, PT_Q_EXPONENT = _rows(
    LAW_PT_NFTSMC, ("cv_over_tc", "k31", "k32", "p32_exponent", "q32_exponent"))
M4_PHI_CHI, M4_DT_GAMMA, M4_LEAKAGE, M4_WIDTH = _rows(LAW_M4, ("phibar_plus_chi", "dt_gamma", "leakage",
                                                               "boundary_width"))
(S_SURFACE_GAIN, S_REACHING_GAIN, S_SIGMA1, S_SIGMA21, S_SIGMA22, S_SIGMA3, S_ALPHA, S_WIDTH,
 S_USE_LEAKAGE) = range(len(M4_SCALARS))


@nb.njit(inline="always", **_JIT)
def _sign(x):
    """``np.sign``: -1, 0 or 1, NaN for NaN."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return x * 0.0  # 0 (or NaN)


@nb.njit(inline="always", **_JIT)
def _sig(x, power):
    """``sig(x)^a = |x|^a sign(x)`` (:func:`agents.base.sig`)."""
    return abs(x) ** power * _sign(x)


@nb.njit(inline="always", **_JIT)
def _ratio(x, t):
    """``|x| / t`` with ``t = |x|^c``: ``|x|^(1 - c)`` from the power already taken (0 at ``x = 0``)."""
    return abs(x) / t if t > 0.0 else 0.0 * t


@nb.njit(inline="always", **_JIT)
def _switch(s, kind, width):
    """:func:`agents.base.switching_function`: ``sign(s)`` or ``clip(s / width, -1, 1)``."""
    if kind == SWITCH_SIGN:
        return _sign(s)
    z = s / width
    if z > 1.0:
        return 1.0
    if z < -1.0:
        return -1.0
    return z


@nb.njit(inline="always", **_JIT)
def _softmax_sets(logs, k, out, o, stride):
    """``out[o + j * stride] = exp(L_j - max L) / sum exp(L - max L)`` (:func:`agents.m4.normalized_basis`)."""
    top = logs[0]
    for j in range(1, k):
        if logs[j] > top:
            top = logs[j]
    total = 0.0
    for j in range(k):
        logs[j] = np.exp(logs[j] - top)
        total += logs[j]
    for j in range(k):
        out[o + j * stride] = logs[j] / total


@nb.njit(**_JIT)
def _any_singular(lo, hi, obs):
    for i in range(lo, hi):
        if abs(np.cos(obs[i, O_THETA])) < SINGULAR_COS_THETA:
            return True
    return False


@nb.njit(inline="always", **_JIT)
def _tracking_errors_row(o, trig, eta_rate, jdot_nu, e1, e1_dot):
    """``e1``, ``e1_dot`` and ``J_dot nu`` of one observation (:meth:`agents.base.Controller.tracking_errors`)."""
    eta, nu = o[O_ETA:O_ETA + 6], o[O_NU:O_NU + 6]
    attitude_trig(eta, trig)
    kinematic_terms_row(trig, nu, eta_rate, jdot_nu)
    for j in range(6):
        e = eta[j] - o[O_ETA_D + j]
        if j >= 3:
            e = ssa_scalar(e)
        e1[j] = e
        e1_dot[j] = eta_rate[j] - o[O_ETA_D_DOT + j]


@nb.njit(inline="always", **_JIT)
def _smc_command(o, e1, e1_dot, gains, switching, cmd):
    """M1's commanded pose acceleration (:meth:`agents.smc.SlidingModeController.control_terms`)."""
    for j in range(6):
        sj = gains[SMC_K10, j] * e1[j] + e1_dot[j]
        reach = gains[SMC_K11, j] * sj + gains[SMC_K12, j] * _switch(sj, switching, gains[SMC_WIDTH, j])
        cmd[j] = o[O_ETA_D_DDOT + j] - gains[SMC_K10, j] * e1_dot[j] - reach


@nb.njit(inline="always", **_JIT)
def _terminal_command(law, o, e1, e1_dot, gains, switching, cmd):
    """M2's or M3's commanded pose acceleration (:mod:`agents.nftsmc`)."""
    for j in range(6):
        w, b, p, q = gains[TS_W, j], gains[TS_B, j], gains[TS_P, j], gains[TS_Q, j]
        # one power per input: |e1|^p = |e1| |e1|^(p-1), |e1_dot|^q = |e1_dot| / |e1_dot|^(1-q)
        pe = abs(e1[j]) ** (p - 1.0)
        pd = abs(e1_dot[j]) ** (1.0 - q)
        sj = e1[j] + e1[j] * pe / w + _ratio(e1_dot[j], pd) * _sign(e1_dot[j]) / b
        if law == LAW_NFTSMC:
            reach = gains[NFT_K21, j] * sj + gains[NFT_K22, j] * _switch(sj, switching, gains[NFT_WIDTH, j])
        else:
            reach = gains[PT_CV_OVER_TC, j] * (gains[PT_K31, j] * _sig(sj, gains[PT_P_EXPONENT, j])
                                               + gains[PT_K32, j] * _sig(sj, gains[PT_Q_EXPONENT, j]))
        inner = reach + e1_dot[j] + (p / w) * pe * e1_dot[j]
        cmd[j] = o[O_ETA_D_DDOT + j] - (b / q) * pd * inner


@nb.njit(inline="always", **_JIT)
def _m4_surface(e1, e1_dot, gs, scalars, e_pow, s):
    """M4's sliding surface ``s`` (:meth:`agents.m4.PredefinedTimeFuzzySMC.surface`) with the per-DOF surface gains
    ``gs``; ``e_pow = |e1|^(1-alpha)``."""
    sigma1, sigma21, sigma3 = scalars[S_SIGMA1], scalars[S_SIGMA21], scalars[S_SIGMA3]
    alpha = scalars[S_ALPHA]
    # one power per input: with t = |x|^(1-alpha), sig(x)^(2-alpha) = x t and sig(x)^alpha = x / t
    for j in range(6):
        te = abs(e1[j]) ** (1.0 - alpha)
        e_pow[j] = te
        s[j] = e1_dot[j] + gs[j] * (sigma1 * e1[j] + sigma21 * (e1[j] * te)
                                   + sigma3 * (_ratio(e1[j], te) * _sign(e1[j])))


@nb.njit(inline="always", **_JIT)
def _fuzzy_basis_row(e1, e1_dot, centres, width, rules, psi, logs, logs2):
    """M4's fuzzy basis ``psi[k * 6 + dof]`` (:meth:`agents.m4.PredefinedTimeFuzzySMC.fuzzy_basis`)."""
    n_sets = centres.shape[0]
    if rules == RULES_JOINT:
        total = 0.0
        for j in range(6):
            total += e1[j]
        for j in range(6):
            total += e1_dot[j]
        for k in range(n_sets):
            c = centres[k]
            logs[k] = (2.0 * c * total - 12.0 * c * c) / (width * width)
        _softmax_sets(logs, n_sets, psi, 0, 6)
        for k in range(n_sets):
            for j in range(1, 6):
                psi[k * 6 + j] = psi[k * 6]
        return
    for j in range(6):
        for k in range(n_sets):
            z = (e1[j] - centres[k]) / width
            logs[k] = -(z * z)
            z = (e1_dot[j] - centres[k]) / width
            logs2[k] = -(z * z)
        _softmax_sets(logs, n_sets, psi, j, 6 * n_sets)  # psi_e of set a at rule a * n_sets
        _softmax_sets(logs2, n_sets, logs, 0, 1)  # psi_d, in place
        for a in range(n_sets):
            pe = psi[a * n_sets * 6 + j]
            for b in range(n_sets):
                psi[(a * n_sets + b) * 6 + j] = pe * logs[b]


@nb.njit(inline="always", **_JIT)
def _m4_command(o, w, e1_dot, s, e_pow, psi, gs, gr, gains, scalars, switching, cmd):
    """M4's commanded pose acceleration with the weights ``w`` ``(rules, 6)`` (before their update) and the per-DOF
    surface and reaching gains ``gs``, ``gr``."""
    sigma1, sigma21, sigma22, sigma3 = scalars[S_SIGMA1], scalars[S_SIGMA21], scalars[S_SIGMA22], scalars[S_SIGMA3]
    alpha = scalars[S_ALPHA]
    a2 = 2.0 - alpha
    for j in range(6):
        estimate = 0.0
        for k in range(w.shape[0]):
            estimate += w[k, j] * psi[k * 6 + j]
        p_term = gs[j] * (sigma1 * e1_dot[j] + sigma21 * a2 * e_pow[j] * e1_dot[j])
        sj = s[j]
        ts = abs(sj) ** (1.0 - alpha)
        tau_r = (gr[j] * (sigma1 * sj + sigma22 * (sj * ts) + sigma3 * (_ratio(sj, ts) * _sign(sj)))
                 + gains[M4_PHI_CHI, j] * _switch(sj, switching, gains[M4_WIDTH, j]))
        cmd[j] = o[O_ETA_D_DDOT + j] - estimate - p_term - tau_r


@nb.njit(inline="always", **_JIT)
def _adapt_weights(w, s, psi, gains, scalars):
    """M4's adaptive law, forward Euler: ``What += dt gamma (s Psi - leakage What)``."""
    for k in range(w.shape[0]):
        for j in range(6):
            update = s[j] * psi[k * 6 + j]
            if scalars[S_USE_LEAKAGE] > 0.0:
                update = update - gains[M4_LEAKAGE, j] * w[k, j]
            w[k, j] += gains[M4_DT_GAMMA, j] * update


@nb.njit(inline="always", **_JIT)
def _adapt_weights_modulated(w, s, psi, gains, mod):
    """M4's adaptive law under a modulation row ``mod`` ``(4, 6)``: ``What += dt gamma m_gamma (s Psi - (leakage +
    m_leakage) What)`` (:meth:`agents.m4.PredefinedTimeFuzzySMC.set_modulation`)."""
    for k in range(w.shape[0]):
        for j in range(6):
            update = s[j] * psi[k * 6 + j] - (gains[M4_LEAKAGE, j] + mod[MOD_LEAKAGE, j]) * w[k, j]
            w[k, j] += (gains[M4_DT_GAMMA, j] * mod[MOD_GAMMA, j]) * update


@nb.njit(inline="always", **_JIT)
def _computed_torque_row(i, trig, nu, cmd, jdot_nu, model, mass_matrix, nu_dot, bias, g, tau, action, scale):
    """``tau[i]`` for the commanded pose acceleration on the nominal model (and the clipped ``action[i]``)
    (:meth:`agents.nominal.NominalModel.wrench_for_pose_acceleration`)."""
    for j in range(6):
        cmd[j] = cmd[j] - jdot_nu[j]
    solve_jacobian_row(trig, cmd, nu_dot)
    coriolis_force_row(mass_matrix, nu, bias)
    if model[M_RESTORING] > 0.0:
        restoring_force_row(trig, model[M_WEIGHT], model[M_BUOYANCY], model[M_RG:M_RG + 3],
                            model[M_RB:M_RB + 3], g)
    for j in range(6):
        b = bias[j] + (model[M_DLIN + j] + model[M_DQUAD + j] * abs(nu[j])) * nu[j]
        if model[M_RESTORING] > 0.0:
            b = b + g[j]
        t = b + model[M_MASS + j] * nu_dot[j]
        tau[i, j] = t
        if scale.shape[0]:
            a = t / scale[j]
            if a > 1.0:
                a = 1.0
            elif a < -1.0:
                a = -1.0
            action[i, j] = a


@nb.njit(**_JIT)
def _control_range(lo, hi, law, obs, reset, weights, model, mass_matrix, gains, scalars, centres, rules, switching,
                   tau, action, scale, modulation):
    """Rows ``lo..hi-1``: ``tau[i]`` (and ``action[i]`` if ``scale`` is not empty), M4's weights updated."""
    trig, eta_rate, jdot_nu = np.empty(6), np.empty(6), np.empty(6)
    e1, e1_dot, s, cmd, nu_dot, bias, g = (np.empty(6), np.empty(6), np.empty(6), np.empty(6), np.empty(6),
                                           np.empty(6), np.empty(6))
    e_pow, gs_row, gr_row = np.empty(6), np.empty(6), np.empty(6)
    modulated = modulation.shape[0] > 0
    n_sets = centres.shape[0]
    psi = np.empty(weights.shape[1] * 6)  # psi[k * 6 + dof]
    logs = np.empty(n_sets)
    logs2 = np.empty(n_sets)
    for i in range(lo, hi):
        o = obs[i]
        _tracking_errors_row(o, trig, eta_rate, jdot_nu, e1, e1_dot)
        if law == LAW_SMC:
            _smc_command(o, e1, e1_dot, gains, switching, cmd)
        elif law == LAW_NFTSMC or law == LAW_PT_NFTSMC:
            _terminal_command(law, o, e1, e1_dot, gains, switching, cmd)
        else:
            w = weights[i]
            if reset.shape[0] and reset[i]:
                w[:, :] = 0.0
            for j in range(6):  # the surface and reaching gains of this row (modulated or M4's own)
                gs_row[j] = scalars[S_SURFACE_GAIN] * modulation[i, MOD_SURFACE, j] if modulated \
                    else scalars[S_SURFACE_GAIN]
                gr_row[j] = scalars[S_REACHING_GAIN] * modulation[i, MOD_REACHING, j] if modulated \
                    else scalars[S_REACHING_GAIN]
            _m4_surface(e1, e1_dot, gs_row, scalars, e_pow, s)
            _fuzzy_basis_row(e1, e1_dot, centres, scalars[S_WIDTH], rules, psi, logs, logs2)
            _m4_command(o, w, e1_dot, s, e_pow, psi, gs_row, gr_row, gains, scalars, switching, cmd)
            if modulated:  # after the wrench used What
                _adapt_weights_modulated(w, s, psi, gains, modulation[i])
            else:
                _adapt_weights(w, s, psi, gains, scalars)
        _computed_torque_row(i, trig, o[O_NU:O_NU + 6], cmd, jdot_nu, model, mass_matrix, nu_dot, bias, g, tau,
                             action, scale)


@nb.njit(**_JIT)
def control_serial(law, obs, reset, weights, model, mass_matrix, gains, scalars, centres, rules, switching, tau,
                   action, scale, modulation):
    """The law on every row; ``False`` (nothing computed) if a row is at the pitch singularity."""
    n = obs.shape[0]
    if _any_singular(0, n, obs):
        return False
    _control_range(0, n, law, obs, reset, weights, model, mass_matrix, gains, scalars, centres, rules, switching,
                   tau, action, scale, modulation)
    return True


@nb.njit(parallel=True, **_JIT)
def control_parallel(law, obs, reset, weights, model, mass_matrix, gains, scalars, centres, rules, switching, tau,
                     action, scale, modulation):
    """As :func:`control_serial`, rows split in chunks across threads."""
    n = obs.shape[0]
    n_chunks = min(n, 64)
    # Checked before any row changes state; serially: one parallel region per call (a second one costs a
    # thread wake-up, far more than this loop).
    if _any_singular(0, n, obs):
        return False
    for c in nb.prange(n_chunks):
        _control_range(c * n // n_chunks, (c + 1) * n // n_chunks, law, obs, reset, weights, model, mass_matrix,
                       gains, scalars, centres, rules, switching, tau, action, scale, modulation)
    return True
