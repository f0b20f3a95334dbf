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

from rov_gym.kinematics import (
    SINGULAR_COS_THETA,
    attitude_trig,
    kinematic_terms_row,
    solve_jacobian_row,
    ssa_scalar,
)
from rov_gym.kinetics import coriolis_force_row, restoring_force_row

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
        if abs(np.cos(obs[i, 4])) < SINGULAR_COS_THETA:
            return True
    return False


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
    n_rules = weights.shape[1]
    psi = np.empty(n_rules * 6)  # psi[k * 6 + dof]
    logs = np.empty(n_sets)
    logs2 = np.empty(n_sets)
    for i in range(lo, hi):
        o = obs[i]
        eta, nu = o[0:6], o[6:12]
        # tracking errors (agents.base.Controller.tracking_errors)
        attitude_trig(eta, trig)
        kinematic_terms_row(trig, nu, eta_rate, jdot_nu)
        for j in range(6):
            e = eta[j] - o[12 + j]
            if j >= 3:
                e = ssa_scalar(e)
            e1[j] = e
            e1_dot[j] = eta_rate[j] - o[18 + j]
        # the law's commanded pose acceleration
        if law == LAW_SMC:
            for j in range(6):
                sj = gains[0, j] * e1[j] + e1_dot[j]
                reach = gains[1, j] * sj + gains[2, j] * _switch(sj, switching, gains[3, j])
                cmd[j] = o[24 + j] - gains[0, j] * e1_dot[j] - reach
        elif law == LAW_NFTSMC or law == LAW_PT_NFTSMC:
            for j in range(6):
                w, b, p, q = gains[0, j], gains[1, j], gains[2, j], gains[3, j]
                # one power per input: |e1|^p = |e1| |e1|^(p-1), |e1_dot|^q = |e1_dot| / |e1_dot|^(1-q)
                pe = abs(e1[j]) ** (p - 1.0)
                pd = abs(e1_dot[j]) ** (1.0 - q)
                sj = e1[j] + e1[j] * pe / w + _ratio(e1_dot[j], pd) * _sign(e1_dot[j]) / b
                if law == LAW_NFTSMC:
                    reach = gains[4, j] * sj + gains[5, j] * _switch(sj, switching, gains[6, j])
                else:
                    reach = gains[4, j] * (gains[5, j] * _sig(sj, gains[7, j]) + gains[6, j] * _sig(sj, gains[8, j]))
                inner = reach + e1_dot[j] + (p / w) * pe * e1_dot[j]
                cmd[j] = o[24 + j] - (b / q) * pd * inner
        else:
            gs, gr, sigma1, sigma21, sigma22, sigma3, alpha, width = (scalars[0], scalars[1], scalars[2], scalars[3],
                                                                      scalars[4], scalars[5], scalars[6], scalars[7])
            if reset.shape[0] and reset[i]:
                for k in range(n_rules):
                    for j in range(6):
                        weights[i, k, j] = 0.0
            for j in range(6):  # the surface and reaching gains of this row (modulated or M4's own)
                gs_row[j] = gs * modulation[i, MOD_SURFACE, j] if modulated else gs
                gr_row[j] = gr * modulation[i, MOD_REACHING, j] if modulated else gr
            # one power per input: with t = |x|^(1-alpha), sig(x)^(2-alpha) = x t and sig(x)^alpha = x / t
            for j in range(6):
                te = abs(e1[j]) ** (1.0 - alpha)
                e_pow[j] = te
                s[j] = e1_dot[j] + gs_row[j] * (sigma1 * e1[j] + sigma21 * (e1[j] * te)
                                         + sigma3 * (_ratio(e1[j], te) * _sign(e1[j])))
            # fuzzy basis Psi (agents.m4.PredefinedTimeFuzzySMC.fuzzy_basis)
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
            else:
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
            a2 = 2.0 - alpha
            for j in range(6):
                estimate = 0.0
                for k in range(n_rules):
                    estimate += weights[i, k, j] * psi[k * 6 + j]
                p_term = gs_row[j] * (sigma1 * e1_dot[j] + sigma21 * a2 * e_pow[j] * e1_dot[j])
                sj = s[j]
                ts = abs(sj) ** (1.0 - alpha)
                tau_r = (gr_row[j] * (sigma1 * sj + sigma22 * (sj * ts) + sigma3 * (_ratio(sj, ts) * _sign(sj)))
                         + gains[0, j] * _switch(sj, switching, gains[3, j]))
                cmd[j] = o[24 + j] - estimate - p_term - tau_r
            # adaptive law, forward Euler: What += dt gamma (s Psi - leakage What), after the wrench used What
            for k in range(n_rules):
                for j in range(6):
                    update = s[j] * psi[k * 6 + j]
                    if modulated:
                        update = update - (gains[2, j] + modulation[i, MOD_LEAKAGE, j]) * weights[i, k, j]
                        weights[i, k, j] += (gains[1, j] * modulation[i, MOD_GAMMA, j]) * update
                        continue
                    if scalars[8] > 0.0:
                        update = update - gains[2, j] * weights[i, k, j]
                    weights[i, k, j] += gains[1, j] * update
        # computed torque on the nominal model (agents.nominal.NominalModel.wrench_for_pose_acceleration)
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
