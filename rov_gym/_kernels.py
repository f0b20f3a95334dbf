"""Compiled (numba) kernels: the Fossen equations of motion in product form, and RK4.

These are the hot loop of every environment. The equations are the same as the
matrix forms in :mod:`rov_gym.kinetics` (tested equal there), written out as
vector products so that no 6x6 matrix is built per step:

    C(nu) nu = [w x a, v x a + w x b],  a = M11 v + M12 w,  b = M21 v + M22 w.

Vehicle parameters are packed per environment into one row of ``PARAM_SIZE``
floats (see :func:`rov_gym.kinetics.pack_params`), so randomised plants batch.
The fluid the vehicle moves in is one row of ``CURRENT_SIZE`` floats per environment:
its velocity and its acceleration in NED at the vehicle (``CUR_*``), held over a control period.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from rov_gym.spaces import OBS_ETA, OBS_ETA_D, OBS_REF_SIZE, OBS_T

# Layout of a packed parameter row: the start of each block (integers, for the compiled code) ...
P_MASS, P_WEIGHT, P_BUOYANCY = 0, 1, 2
P_RG0 = 3  # centre of gravity (3)
P_RB0 = 6  # centre of buoyancy (3)
P_IO0 = 9  # inertia about the origin, row-major 3x3
P_MA0 = 18  # added-mass magnitudes (6)
P_DLIN0 = 24  # linear damping (6)
P_DQUAD0 = 30  # quadratic damping (6)
P_MINV0 = 36  # (M_RB + M_A)^-1, row-major 6x6
PARAM_SIZE = 72
# ... and the same blocks as slices (for NumPy code).
P_RG = slice(P_RG0, P_RG0 + 3)
P_RB = slice(P_RB0, P_RB0 + 3)
P_IO = slice(P_IO0, P_IO0 + 9)
P_MA = slice(P_MA0, P_MA0 + 6)
P_DLIN = slice(P_DLIN0, P_DLIN0 + 6)
P_DQUAD = slice(P_DQUAD0, P_DQUAD0 + 6)
P_MINV = slice(P_MINV0, P_MINV0 + 36)
NAV_STATES = 12  # eta (6) + nu (6)
NU0 = 6  # start of nu in a state row

# Layout of a row of the fluid array ``current``: velocity (3) and acceleration (3) in NED at the vehicle.
CUR_VELOCITY, CUR_ACCELERATION = 0, 3
CURRENT_SIZE = 6

# Layout of the thruster-fault array ``faults`` (N, FAULT_ROWS, n_act): a thruster's command is multiplied
# by its gain (1: healthy, 1 - lambda: loss of effectiveness) or, where the stuck flag is > 0, replaced by the
# stuck value.
FAULT_GAIN, FAULT_STUCK_VALUE, FAULT_STUCK = 0, 1, 2
FAULT_ROWS = 3

# Strict IEEE arithmetic (no fastmath): FMA contraction or reassociation would let the serial and the
# threaded kernel (compiled in different contexts) round differently, and results must be bit-for-bit
# independent of how environments are batched (single env, vector env, Ray batches).
_JIT = dict(nogil=True, cache=True, fastmath=False, error_model="numpy")


# Layout of the packed configuration of a control step (``cfg``, see :func:`pack_step_config`).
C_DT, C_NSUB, C_ACT_D = 0, 1, 2
C_LIMITS = 3  # max position error, max speed, max pitch
C_WEIGHTS = 6  # reward: position, attitude, effort, divergence penalty
C_SCALE = 10  # action scale (6)
C_NOISE = 16  # 1.0 if the observation carries sensor noise
C_NOISE_STD = 17  # (12)
C_NSTEPS = 29  # control steps in an episode (truncation)
CFG_SIZE = 30
# Layout of a row of the info array: eta (6), nu (6), eta_d, tau_request, tau_applied.
INFO_ETA, INFO_NU, INFO_ETA_D, INFO_TAU_REQUEST, INFO_TAU_APPLIED = 0, 6, 12, 18, 24
INFO_SIZE = 30


def pack_step_config(dt, n_sub, act_d, limits, weights, scale, noise_std, n_steps):
    """The scalars and short vectors of a control step in one array (layout ``C_*``): one kernel argument."""
    cfg = np.zeros(CFG_SIZE)
    cfg[C_DT], cfg[C_NSUB], cfg[C_ACT_D], cfg[C_NSTEPS] = dt, n_sub, act_d, n_steps
    cfg[C_LIMITS:C_LIMITS + 3] = limits
    cfg[C_WEIGHTS:C_WEIGHTS + 4] = weights
    cfg[C_SCALE:C_SCALE + 6] = scale
    if noise_std is not None:
        cfg[C_NOISE] = 1.0
        cfg[C_NOISE_STD:C_NOISE_STD + 12] = noise_std
    return cfg


def healthy_faults(n: int, n_act: int) -> np.ndarray:
    """A ``faults`` array (layout ``FAULT_*``) of ``n`` environments with every thruster healthy."""
    faults = np.zeros((n, FAULT_ROWS, n_act))
    faults[:, FAULT_GAIN] = 1.0
    return faults


_TWO_PI = 2.0 * np.pi


@nb.njit(inline="always", **_JIT)
def ssa_scalar(angle):
    """Smallest signed angle ``(a + pi) % (2 pi) - pi`` (:func:`rov_gym.kinematics.ssa`), bit for bit.

    ``fmod(t, 2 pi)`` is ``t`` itself for ``0 <= t < 2 pi``, so the common case skips the (slow) remainder.
    """
    t = angle + np.pi
    if 0.0 <= t < _TWO_PI:
        return t - np.pi
    return t % _TWO_PI - np.pi


#: Above this angle increment the RK4 stages evaluate sin/cos directly instead of by angle addition.
TRIG_SHIFT_MAX = 0.1


@nb.njit(inline="always", **_JIT)
def attitude_trig(x, trig):
    """``trig = [cos phi, sin phi, cos theta, sin theta, cos psi, sin psi]`` of a pose or state ``x``."""
    for k in range(3):
        trig[2 * k] = np.cos(x[3 + k])
        trig[2 * k + 1] = np.sin(x[3 + k])


@nb.njit(inline="always", **_JIT)
def _shifted_cos_sin(c0, s0, d):
    """cos and sin of ``angle + d`` from those of ``angle`` (``c0``, ``s0``), for ``|d| <= TRIG_SHIFT_MAX``.

    The Taylor series of ``sin d`` and ``cos d`` below are exact to double precision there (truncation below
    1e-18): three sin/cos pairs per RK4 stage become a few multiplications.
    """
    d2 = d * d
    sd = d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0 * (1.0 - d2 / 72.0))))
    cd = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0 * (1.0 - d2 / 56.0 * (1.0 - d2 / 90.0))))
    return c0 * cd - s0 * sd, s0 * cd + c0 * sd


@nb.njit(inline="always", **_JIT)
def _cos_sin_moved(c0, s0, angle, d):
    """cos and sin of ``angle``, which moved by ``d`` from the angle whose are ``c0``, ``s0``: the addition theorem
    (:func:`_shifted_cos_sin`) for ``|d| <= TRIG_SHIFT_MAX``, the library functions above."""
    if abs(d) > TRIG_SHIFT_MAX:
        return np.cos(angle), np.sin(angle)
    return _shifted_cos_sin(c0, s0, d)


# ---------------------------------------------------------------------------------------------
# The equations of motion, one term per function (Fossen 2021; docs/model.md#kinetics), inlined into
# _kinetics. They run across environments: a block of up to LANES environments lives in a workspace of rows
# (``ws``, one row of LANES floats per quantity, environment = lane), and every function reads lane ``l`` of
# the rows it names. With every row offset a constant the compiler proves the rows apart and vectorises the
# loop over lanes; each lane's arithmetic is the same IEEE operations in the same order as one environment's
# alone, so results do not depend on the block an environment is stepped in.

#: Environments per block of the vectorised dynamics (a row of the workspace).
LANES = 4
# Rows of the workspace: the state's eta and nu, the RK4 stage state, its slope and the slopes' weighted sum
# (NAV_STATES rows each), the cos/sin of the step's start and of the stage's attitude, the wrench, the
# parameters and the fluid.
W_X, W_STAGE, W_SLOPE, W_SUM = (k * NAV_STATES for k in range(4))
W_TRIG0 = 4 * NAV_STATES
W_TRIG = W_TRIG0 + 6
W_TAU = W_TRIG + 6
W_PRM = W_TAU + 6
W_FLUID = W_PRM + PARAM_SIZE
W_ROWS = W_FLUID + CURRENT_SIZE


@nb.njit(inline="always", **_JIT)
def _w(ws, row, l):
    """Lane ``l`` of workspace row ``row``."""
    return ws[row * LANES + l]


@nb.njit(inline="always", **_JIT)
def _rotation_entries(cf, sf, ct, st, cp, sp):
    """The entries of ``R = Rz Ry Rx`` (body -> NED), row-major, from the cos/sin of roll, pitch and yaw."""
    return (cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st,
            sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf,
            -st, ct * sf, ct * cf)


@nb.njit(inline="always", **_JIT)
def _rotation(trig):
    """The entries of ``R`` from :func:`attitude_trig`'s ``trig``."""
    return _rotation_entries(trig[0], trig[1], trig[2], trig[3], trig[4], trig[5])


@nb.njit(inline="always", **_JIT)
def _to_body(rot, vn, ve, vd):
    """``R^T v`` of an NED vector ``v``."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot
    return (r00 * vn + r10 * ve + r20 * vd,
            r01 * vn + r11 * ve + r21 * vd,
            r02 * vn + r12 * ve + r22 * vd)


@nb.njit(inline="always", **_JIT)
def _nu(ws, x, l):
    """``nu = (u, v, w, p, q, r)`` of the state in rows ``x``."""
    return (_w(ws, x + NU0, l), _w(ws, x + NU0 + 1, l), _w(ws, x + NU0 + 2, l), _w(ws, x + NU0 + 3, l),
            _w(ws, x + NU0 + 4, l), _w(ws, x + NU0 + 5, l))


@nb.njit(inline="always", **_JIT)
def _pose_rate(ws, x, t, d, rot, l):
    """``d/dt eta = J(eta) nu`` (kinematics) into rows ``d``."""
    uu, vv, ww, p, q, r = _nu(ws, x, l)
    cf, sf, ct, st = _w(ws, t, l), _w(ws, t + 1, l), _w(ws, t + 2, l), _w(ws, t + 3, l)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot
    ws[d * LANES + l] = r00 * uu + r01 * vv + r02 * ww
    ws[(d + 1) * LANES + l] = r10 * uu + r11 * vv + r12 * ww
    ws[(d + 2) * LANES + l] = r20 * uu + r21 * vv + r22 * ww
    tt = st / ct
    ws[(d + 3) * LANES + l] = p + (sf * q + cf * r) * tt
    ws[(d + 4) * LANES + l] = cf * q - sf * r
    ws[(d + 5) * LANES + l] = (sf * q + cf * r) / ct


@nb.njit(inline="always", **_JIT)
def _coriolis_from_momenta(u, v, w, p, q, r, ax, ay, az, bx, by, bz):
    """``C(nu) nu = [omega x a, nu1 x a + omega x b]`` of Fossen's formula for a symmetric ``M``, from the momenta
    ``a = M11 nu1 + M12 nu2``, ``b = M21 nu1 + M22 nu2`` (``nu1 = [u, v, w]``, ``omega = [p, q, r]``)."""
    return (q * az - r * ay,
            r * ax - p * az,
            p * ay - q * ax,
            (v * az - w * ay) + (q * bz - r * by),
            (w * ax - u * az) + (r * bx - p * bz),
            (u * ay - v * ax) + (p * by - q * bx))


@nb.njit(inline="always", **_JIT)
def _rigid_body_coriolis(ws, x, l):
    """``C_RB(nu) nu`` with ``a = m (v + w x r_g)``, ``b = m r_g x v + I_o w``."""
    uu, vv, ww, p, q, r = _nu(ws, x, l)
    m = _w(ws, W_PRM + P_MASS, l)
    g = W_PRM + P_RG0
    gx, gy, gz = _w(ws, g, l), _w(ws, g + 1, l), _w(ws, g + 2, l)
    io = W_PRM + P_IO0
    ax = m * (uu + (q * gz - r * gy))
    ay = m * (vv + (r * gx - p * gz))
    az = m * (ww + (p * gy - q * gx))
    bx = m * (gy * ww - gz * vv) + _w(ws, io, l) * p + _w(ws, io + 1, l) * q + _w(ws, io + 2, l) * r
    by = m * (gz * uu - gx * ww) + _w(ws, io + 3, l) * p + _w(ws, io + 4, l) * q + _w(ws, io + 5, l) * r
    bz = m * (gx * vv - gy * uu) + _w(ws, io + 6, l) * p + _w(ws, io + 7, l) * q + _w(ws, io + 8, l) * r
    return _coriolis_from_momenta(uu, vv, ww, p, q, r, ax, ay, az, bx, by, bz)


@nb.njit(inline="always", **_JIT)
def _added_mass_coriolis(ur, vr, wr, p, q, r, ws, l):
    """``C_A(nu_r) nu_r`` with diagonal ``M_A``."""
    ma = W_PRM + P_MA0
    aax, aay, aaz = _w(ws, ma, l) * ur, _w(ws, ma + 1, l) * vr, _w(ws, ma + 2, l) * wr
    bax, bay, baz = _w(ws, ma + 3, l) * p, _w(ws, ma + 4, l) * q, _w(ws, ma + 5, l) * r
    return _coriolis_from_momenta(ur, vr, wr, p, q, r, aax, aay, aaz, bax, bay, baz)


@nb.njit(inline="always", **_JIT)
def _damping(ur, vr, wr, p, q, r, ws, l):
    """``D(nu_r) nu_r = (D_lin + D_quad |nu_r|) nu_r``."""
    dl, dq = W_PRM + P_DLIN0, W_PRM + P_DQUAD0
    return ((_w(ws, dl, l) + _w(ws, dq, l) * abs(ur)) * ur,
            (_w(ws, dl + 1, l) + _w(ws, dq + 1, l) * abs(vr)) * vr,
            (_w(ws, dl + 2, l) + _w(ws, dq + 2, l) * abs(wr)) * wr,
            (_w(ws, dl + 3, l) + _w(ws, dq + 3, l) * abs(p)) * p,
            (_w(ws, dl + 4, l) + _w(ws, dq + 4, l) * abs(q)) * q,
            (_w(ws, dl + 5, l) + _w(ws, dq + 5, l) * abs(r)) * r)


@nb.njit(inline="always", **_JIT)
def _restoring(ws, t, l):
    """``g(eta)``, Fossen's ``gvect``."""
    cf, sf, ct, st = _w(ws, t, l), _w(ws, t + 1, l), _w(ws, t + 2, l), _w(ws, t + 3, l)
    W, B = _w(ws, W_PRM + P_WEIGHT, l), _w(ws, W_PRM + P_BUOYANCY, l)
    g, b = W_PRM + P_RG0, W_PRM + P_RB0
    gx, gy, gz = _w(ws, g, l), _w(ws, g + 1, l), _w(ws, g + 2, l)
    bxb, byb, bzb = _w(ws, b, l), _w(ws, b + 1, l), _w(ws, b + 2, l)
    wb = W - B
    return (wb * st,
            -wb * ct * sf,
            -wb * ct * cf,
            -(gy * W - byb * B) * ct * cf + (gz * W - bzb * B) * ct * sf,
            (gz * W - bzb * B) * st + (gx * W - bxb * B) * ct * cf,
            -(gx * W - bxb * B) * ct * sf - (gy * W - byb * B) * st)


@nb.njit(inline="always", **_JIT)
def _current_rotation_force(cbx, cby, cbz, p, q, r, ws, l):
    """``M_A [nu_c_dot; 0]`` with ``nu_c_dot = -w x v_c^b`` (the body-frame change of a current fixed in NED)."""
    ma = W_PRM + P_MA0
    return (_w(ws, ma, l) * -(q * cbz - r * cby),
            _w(ws, ma + 1, l) * -(r * cbx - p * cbz),
            _w(ws, ma + 2, l) * -(p * cby - q * cbx))


@nb.njit(inline="always", **_JIT)
def _fluid_acceleration_force(rot, ws, l):
    """``(rho V + M_A) R^T a_f``: Froude-Krylov and added-mass force of a fluid accelerating at ``a_f`` (NED).

    ``rho V = B m / W`` (displaced mass; ``W / m`` is the vehicle's gravity). Zero for ``a_f = 0``.
    """
    a = W_FLUID + CUR_ACCELERATION
    abx, aby, abz = _to_body(rot, _w(ws, a, l), _w(ws, a + 1, l), _w(ws, a + 2, l))
    displaced = _w(ws, W_PRM + P_BUOYANCY, l) * _w(ws, W_PRM + P_MASS, l) / _w(ws, W_PRM + P_WEIGHT, l)
    ma = W_PRM + P_MA0
    return ((displaced + _w(ws, ma, l)) * abx, (displaced + _w(ws, ma + 1, l)) * aby,
            (displaced + _w(ws, ma + 2, l)) * abz)


@nb.njit(inline="always", **_JIT)
def _inverse_mass_row(ws, i, l, f0, f1, f2, f3, f4, f5):
    """Row ``i`` of ``(M_RB + M_A)^-1 f`` (written out: a loop over ``i`` would keep the lanes from vectorising)."""
    o = W_PRM + P_MINV0 + 6 * i
    return (_w(ws, o, l) * f0 + _w(ws, o + 1, l) * f1 + _w(ws, o + 2, l) * f2
            + _w(ws, o + 3, l) * f3 + _w(ws, o + 4, l) * f4 + _w(ws, o + 5, l) * f5)


@nb.njit(inline="always", **_JIT)
def _kinetics(ws, x, t, d, l):
    """``d/dt [eta, nu]`` of lane ``l`` into rows ``d``, from the state in rows ``x``, its cos/sin in rows ``t``,
    the wrench, parameters and fluid rows."""
    rot = _rotation_entries(_w(ws, t, l), _w(ws, t + 1, l), _w(ws, t + 2, l), _w(ws, t + 3, l), _w(ws, t + 4, l),
                            _w(ws, t + 5, l))
    _pose_rate(ws, x, t, d, rot, l)
    uu, vv, ww, p, q, r = _nu(ws, x, l)
    # current in body frame, relative velocity
    v = W_FLUID + CUR_VELOCITY
    cbx, cby, cbz = _to_body(rot, _w(ws, v, l), _w(ws, v + 1, l), _w(ws, v + 2, l))
    ur, vr, wr = uu - cbx, vv - cby, ww - cbz
    crb0, crb1, crb2, crb3, crb4, crb5 = _rigid_body_coriolis(ws, x, l)
    ca0, ca1, ca2, ca3, ca4, ca5 = _added_mass_coriolis(ur, vr, wr, p, q, r, ws, l)
    d0, d1, d2, d3, d4, d5 = _damping(ur, vr, wr, p, q, r, ws, l)
    g0, g1, g2, g3, g4, g5 = _restoring(ws, t, l)
    mc0, mc1, mc2 = _current_rotation_force(cbx, cby, cbz, p, q, r, ws, l)
    fa0, fa1, fa2 = _fluid_acceleration_force(rot, ws, l)
    f0 = _w(ws, W_TAU, l) - crb0 - ca0 - d0 - g0 + mc0 + fa0
    f1 = _w(ws, W_TAU + 1, l) - crb1 - ca1 - d1 - g1 + mc1 + fa1
    f2 = _w(ws, W_TAU + 2, l) - crb2 - ca2 - d2 - g2 + mc2 + fa2
    f3 = _w(ws, W_TAU + 3, l) - crb3 - ca3 - d3 - g3
    f4 = _w(ws, W_TAU + 4, l) - crb4 - ca4 - d4 - g4
    f5 = _w(ws, W_TAU + 5, l) - crb5 - ca5 - d5 - g5
    n = d + NU0
    ws[n * LANES + l] = _inverse_mass_row(ws, 0, l, f0, f1, f2, f3, f4, f5)
    ws[(n + 1) * LANES + l] = _inverse_mass_row(ws, 1, l, f0, f1, f2, f3, f4, f5)
    ws[(n + 2) * LANES + l] = _inverse_mass_row(ws, 2, l, f0, f1, f2, f3, f4, f5)
    ws[(n + 3) * LANES + l] = _inverse_mass_row(ws, 3, l, f0, f1, f2, f3, f4, f5)
    ws[(n + 4) * LANES + l] = _inverse_mass_row(ws, 4, l, f0, f1, f2, f3, f4, f5)
    ws[(n + 5) * LANES + l] = _inverse_mass_row(ws, 5, l, f0, f1, f2, f3, f4, f5)


@nb.njit(inline="always", **_JIT)
def _actuator_wrench(n, ws, u_lanes, act_x, act_dx, alloc, act_a, act_b, act_c, act_d, order):
    """Per-thruster linear SISO dynamics (order 0 = pass-through) into ``act_dx``, allocated wrench into the
    wrench rows, from the thruster commands ``u_lanes`` and the actuator states ``act_x`` (their own arrays,
    lanes in the last axis: their row offsets vary with the actuator). Lane by lane, the wrench summed in
    registers: its loops' lengths are the actuator's, too short to vectorise across lanes with profit."""
    for l in range(n):
        t0, t1, t2, t3, t4, t5 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        for j in range(alloc.shape[1]):
            uj = u_lanes[j, l]
            y = act_d * uj
            base = j * order
            for a in range(order):
                y += act_c[a] * act_x[base + a, l]
                acc = act_b[a] * uj
                for b in range(order):
                    acc += act_a[a, b] * act_x[base + b, l]
                act_dx[base + a, l] = acc
            t0 += alloc[0, j] * y
            t1 += alloc[1, j] * y
            t2 += alloc[2, j] * y
            t3 += alloc[3, j] * y
            t4 += alloc[4, j] * y
            t5 += alloc[5, j] * y
        ws[W_TAU * LANES + l] = t0
        ws[(W_TAU + 1) * LANES + l] = t1
        ws[(W_TAU + 2) * LANES + l] = t2
        ws[(W_TAU + 3) * LANES + l] = t3
        ws[(W_TAU + 4) * LANES + l] = t4
        ws[(W_TAU + 5) * LANES + l] = t5


@nb.njit(inline="always", **_JIT)
def _derivative(n, ws, u_lanes, act_stage, act_slope, alloc, act_a, act_b, act_c, act_d, order):
    """``d/dt [eta, nu, actuator states]`` of lanes ``0..n-1`` at the stage state (rows ``W_STAGE``, cos/sin in
    rows ``W_TRIG``, actuator states ``act_stage``) into rows ``W_SLOPE`` and ``act_slope``. Without actuator
    dynamics (order 0) the wrench rows are the caller's, computed once for the control period."""
    if order > 0:
        _actuator_wrench(n, ws, u_lanes, act_stage, act_slope, alloc, act_a, act_b, act_c, act_d, order)
    for l in range(n):
        _kinetics(ws, W_STAGE, W_TRIG, W_SLOPE, l)


@nb.njit(inline="always", **_JIT)
def _attitude_trig_lanes(n, ws, x, t):
    """:func:`attitude_trig` of the state in rows ``x`` into rows ``t``."""
    for k in range(3):
        for l in range(n):
            ws[(t + 2 * k) * LANES + l] = np.cos(_w(ws, x + 3 + k, l))
            ws[(t + 2 * k + 1) * LANES + l] = np.sin(_w(ws, x + 3 + k, l))


@nb.njit(inline="always", **_JIT)
def _trig_shift_lanes(n, ws, x0, t0, x, t):
    """:func:`_cos_sin_moved` of the three angles across lanes: the series on every lane (a loop that vectorises),
    then the library functions on the lanes whose angle moved more than ``TRIG_SHIFT_MAX``."""
    for k in range(3):
        far = False
        for l in range(n):
            d = _w(ws, x + 3 + k, l) - _w(ws, x0 + 3 + k, l)
            far |= abs(d) > TRIG_SHIFT_MAX
            c, s = _shifted_cos_sin(_w(ws, t0 + 2 * k, l), _w(ws, t0 + 2 * k + 1, l), d)
            ws[(t + 2 * k) * LANES + l] = c
            ws[(t + 2 * k + 1) * LANES + l] = s
        if far:
            for l in range(n):
                angle = _w(ws, x + 3 + k, l)
                if abs(angle - _w(ws, x0 + 3 + k, l)) > TRIG_SHIFT_MAX:
                    ws[(t + 2 * k) * LANES + l] = np.cos(angle)
                    ws[(t + 2 * k + 1) * LANES + l] = np.sin(angle)


@nb.njit(inline="always", **_JIT)
def rk4_workspace(n_act_states, n_act):
    """``(ws, act_states, u_lanes)``: the workspace rows of a block of LANES environments, the actuator states
    ``(4, n_act_states, LANES)`` (the state, the stage state, its slope and the slopes' sum) and the thruster
    commands ``(n_act, LANES)``."""
    return np.empty(W_ROWS * LANES), np.empty((4, n_act_states, LANES)), np.empty((n_act, LANES))


@nb.njit(inline="always", **_JIT)
def _load_lanes(rows, n, state, u, params, current, ws, act_x, u_lanes):
    """Copy environments ``rows[:n]`` into lanes ``0..n-1``: state, thruster commands, parameters, fluid."""
    na = act_x.shape[0]
    for l in range(n):
        i = rows[l]
        for k in range(NAV_STATES):
            ws[(W_X + k) * LANES + l] = state[i, k]
        for k in range(na):
            act_x[k, l] = state[i, NAV_STATES + k]
        for k in range(PARAM_SIZE):
            ws[(W_PRM + k) * LANES + l] = params[i, k]
        for k in range(CURRENT_SIZE):
            ws[(W_FLUID + k) * LANES + l] = current[i, k]
        for k in range(u.shape[1]):
            u_lanes[k, l] = u[i, k]


@nb.njit(inline="always", **_JIT)
def _copy_rows(n, ws, src, dst, count):
    """Rows ``dst = src`` (``count`` rows)."""
    for j in range(count):
        for l in range(n):
            ws[(dst + j) * LANES + l] = _w(ws, src + j, l)


@nb.njit(inline="always", **_JIT)
def _axpy_rows(n, ws, x, a, k, out, count):
    """Rows ``out = x + a k``."""
    for j in range(count):
        for l in range(n):
            ws[(out + j) * LANES + l] = _w(ws, x + j, l) + a * _w(ws, k + j, l)


@nb.njit(inline="always", **_JIT)
def _axpy_actuators(n, x, a, k, out):
    """Actuator states ``out = x + a k`` (lanes ``0..n-1``; ``out`` may be ``x``)."""
    for j in range(x.shape[0]):
        for l in range(n):
            out[j, l] = x[j, l] + a * k[j, l]


@nb.njit(inline="always", **_JIT)
def _add_slope(n, ws, stage, act_slope, act_sum):
    """The slopes' sum ``k1 + 2 k2 + 2 k3 + k4`` after stage ``stage``, summed left to right as it is written
    (``1.0 * k`` is ``k`` exactly)."""
    w = 2.0 if stage == 1 or stage == 2 else 1.0
    for j in range(NAV_STATES):
        for l in range(n):
            k = _w(ws, W_SLOPE + j, l)
            ws[(W_SUM + j) * LANES + l] = k if stage == 0 else _w(ws, W_SUM + j, l) + w * k
    for j in range(act_slope.shape[0]):
        for l in range(n):
            k = act_slope[j, l]
            act_sum[j, l] = k if stage == 0 else act_sum[j, l] + w * k


@nb.njit(inline="always", **_JIT)
def rk4_lanes(rows, n, state, u, params, current, alloc, act_a, act_b, act_c, act_d, order, dt, n_sub,
              ws, act_states, u_lanes):
    """Advance environments ``rows[:n]`` (``n <= LANES``) by ``dt`` in ``n_sub`` classical RK4 steps, thruster
    commands ``u`` held (workspace from :func:`rk4_workspace`). One derivative evaluation site serves the four
    stages (one copy of the vectorised kinetics in the compiled code, which the instruction cache holds)."""
    # the views once per block: each view costs two atomic reference-count updates
    act_x, act_stage, act_slope, act_sum = act_states[0], act_states[1], act_states[2], act_states[3]
    na = act_x.shape[0]
    _load_lanes(rows, n, state, u, params, current, ws, act_x, u_lanes)
    if order == 0:  # no actuator dynamics: the wrench is constant over the control period
        _actuator_wrench(n, ws, u_lanes, act_x, act_slope, alloc, act_a, act_b, act_c, act_d, 0)
    h = dt / n_sub
    for _ in range(n_sub):
        for stage in range(4):
            if stage == 0:  # the stage state is the state itself
                _attitude_trig_lanes(n, ws, W_X, W_TRIG0)
                _copy_rows(n, ws, W_X, W_STAGE, NAV_STATES)
                _copy_rows(n, ws, W_TRIG0, W_TRIG, 6)
                for j in range(na):
                    for l in range(n):
                        act_stage[j, l] = act_x[j, l]
            else:
                _trig_shift_lanes(n, ws, W_X, W_TRIG0, W_STAGE, W_TRIG)
            _derivative(n, ws, u_lanes, act_stage, act_slope, alloc, act_a, act_b, act_c, act_d, order)
            _add_slope(n, ws, stage, act_slope, act_sum)
            if stage < 3:  # the next stage state: x + h/2 k1, x + h/2 k2, x + h k3
                a = h if stage == 2 else 0.5 * h
                _axpy_rows(n, ws, W_X, a, W_SLOPE, W_STAGE, NAV_STATES)
                _axpy_actuators(n, act_x, a, act_slope, act_stage)
        _axpy_rows(n, ws, W_X, h / 6.0, W_SUM, W_X, NAV_STATES)
        _axpy_actuators(n, act_x, h / 6.0, act_sum, act_x)
    for l in range(n):
        i = rows[l]
        for k in range(NAV_STATES):
            state[i, k] = _w(ws, W_X + k, l)
        for k in range(na):
            state[i, NAV_STATES + k] = act_x[k, l]


@nb.njit(**_JIT)
def derivative_batch(state, u, params, current, alloc, act_a, act_b, act_c, act_d, order, out):
    """``out[i] = d/dt state[i]`` for every row (used by :func:`rov_gym.kinetics.state_derivative`).

    ``current`` ``(N, CURRENT_SIZE)``: fluid velocity and acceleration in NED (layout ``CUR_*``).
    """
    ws, act_states, u_lanes = rk4_workspace(state.shape[1] - NAV_STATES, u.shape[1])
    act_x, act_dx = act_states[0], act_states[2]  # the state and its slope
    rows = np.empty(LANES, dtype=np.int64)
    for b0 in range(0, state.shape[0], LANES):
        n = min(LANES, state.shape[0] - b0)
        for l in range(n):
            rows[l] = b0 + l
        _load_lanes(rows, n, state, u, params, current, ws, act_x, u_lanes)
        _copy_rows(n, ws, W_X, W_STAGE, NAV_STATES)
        _attitude_trig_lanes(n, ws, W_STAGE, W_TRIG)
        if order == 0:
            _actuator_wrench(n, ws, u_lanes, act_x, act_dx, alloc, act_a, act_b, act_c, act_d, 0)
        _derivative(n, ws, u_lanes, act_x, act_dx, alloc, act_a, act_b, act_c, act_d, order)
        for l in range(n):
            for k in range(NAV_STATES):
                out[b0 + l, k] = _w(ws, W_SLOPE + k, l)
            for k in range(act_x.shape[0]):
                out[b0 + l, NAV_STATES + k] = act_dx[k, l]


#: The error of a step refused for a non-finite action (raised by the simulator and by :func:`noise_blocks_due`).
NON_FINITE_ACTION = "action must be finite (got NaN or inf)"


@nb.njit(**_JIT)
def fill_info_row(info, row, flags, saturated, diverged, pitch, truncated, reward, step_count, dt):
    """A single environment's step outcome in one call (at one environment each NumPy call costs about a
    microsecond inside the stepping loop): ``row[:] = info[0]``, ``flags[:] = row > 0.5``; returns
    ``(t, saturated, diverged, pitch_singular, truncated, reward)`` of environment 0."""
    for j in range(row.shape[0]):
        v = info[0, j]
        row[j] = v
        flags[j] = v > 0.5
    return step_count[0] * dt, saturated[0], diverged[0], pitch[0], truncated[0], reward[0]


@nb.njit(**_JIT)
def copy_action(action, out):
    """``out[0, :] = action`` (float32 or float64 ``(6,)``, into the float64 action row)."""
    for j in range(6):
        out[0, j] = action[j]


@nb.njit(**_JIT)
def sinusoidal_current(step_count, dt, params, base, omega, variation, turn, out):
    """``out[i, :3]``: the randomisation's slowly varying current in NED at mid-period ``(k + 1/2) dt``.

    ``params[i] = (mean speed, heading, speed phase, heading phase)``; speed
    ``V (1 + variation sin(omega t + phase_V))`` towards ``heading + turn sin(omega t / 2 + phase_h)``, added to
    ``base[i]`` (the ``field`` scenario, docs/model.md#scenarios and #d18). Compiled: at one environment the NumPy
    form's dozen ufunc calls cost more than the whole control step.
    """
    for i in range(out.shape[0]):
        t = step_count[i] * dt + 0.5 * dt
        speed = params[i, 0] * (1 + variation * np.sin(omega * t + params[i, 2]))
        heading = params[i, 1] + turn * np.sin(0.5 * omega * t + params[i, 3])
        out[i, 0] = base[i, 0] + speed * np.cos(heading)
        out[i, 1] = base[i, 1] + speed * np.sin(heading)
        out[i, 2] = base[i, 2]


@nb.njit(**_JIT)
def noise_blocks_due(step_count, active, block, action):
    """The active environments whose observation after this step starts a new noise block of ``block`` steps.

    Raises ``ValueError`` first if an active environment's ``action`` is not finite (before any draw: a refused
    step consumes no randomness)."""
    if not _actions_finite(active, action):
        raise ValueError(NON_FINITE_ACTION)
    n = 0
    for i in range(step_count.shape[0]):
        if active[i] and (step_count[i] + 1) % block == 0:
            n += 1
    out = np.empty(n, dtype=np.int64)
    n = 0
    for i in range(step_count.shape[0]):
        if active[i] and (step_count[i] + 1) % block == 0:
            out[n] = i
            n += 1
    return out


# ---------------------------------------------------------------------------------------------
# One control period of one environment, step by step (inlined into _control_range).


@nb.njit(inline="always", **_JIT)
def _load_reference(ref_rows, i, ref):
    """``ref = [eta_d, eta_d_dot, eta_d_ddot]`` of environment ``i`` after the step: the one read of the reference."""
    for j in range(OBS_REF_SIZE):
        ref[j] = ref_rows[i, j]


@nb.njit(inline="always", **_JIT)
def _thruster_commands(i, action, scale, pinv_t, u_min, u_max, faults, tau_req, u):
    """Normalised action -> requested wrench -> saturated thruster commands (then the faults); ``(effort, sat)``.

    ``effort = |clip(a)|^2``; ``sat``: a command hit its limit (the request's saturation, before any fault).
    """
    n_act = u.shape[1]
    effort = 0.0
    for j in range(6):
        a = min(max(action[i, j], -1.0), 1.0)
        effort += a * a
        tau_req[i, j] = a * scale[j]
    sat = False
    for k in range(n_act):
        c = 0.0
        for j in range(6):
            c += tau_req[i, j] * pinv_t[j, k]
        if c > u_max[k]:
            c = u_max[k]
            sat = True
        elif c < u_min[k]:
            c = u_min[k]
            sat = True
        if faults[i, FAULT_STUCK, k] > 0.0:
            c = faults[i, FAULT_STUCK_VALUE, k]
        else:
            c = c * faults[i, FAULT_GAIN, k]
        u[i, k] = c
    return effort, sat


@nb.njit(inline="always", **_JIT)
def _applied_wrench(i, state, u, alloc, act_c, act_d, order, tau_app):
    """``tau_app[i] = alloc (D u + C x_act)``: the wrench the thrusters apply at the end of the step."""
    for j in range(6):
        tau_app[i, j] = 0.0
    for k in range(u.shape[1]):
        y = act_d * u[i, k]
        base = NAV_STATES + k * order
        for a in range(order):
            y += act_c[a] * state[i, base + a]
        for j in range(6):
            tau_app[i, j] += alloc[j, k] * y


@nb.njit(inline="always", **_JIT)
def _divergence(i, state, ref, limits):
    """``(bad, pitch)``: non-finite, too far from the reference, too fast, or near the pitch singularity."""
    ns = state.shape[1]
    finite = True
    for j in range(ns):
        if not np.isfinite(state[i, j]):
            finite = False
    bad = not finite
    if finite:
        for j in range(3):
            if abs(state[i, j] - ref[j]) > limits[0]:
                bad = True
        for j in range(NU0, NAV_STATES):
            if abs(state[i, j]) > limits[1]:
                bad = True
    pitch = finite and abs(state[i, 4]) > limits[2]
    return bad or pitch, pitch


@nb.njit(inline="always", **_JIT)
def _tracking_reward(i, state, ref, limits, weights, effort, bad):
    """Reward on the true tracking error, angles as smallest signed angles (see ``RewardConfig``)."""
    ep, ea = 0.0, 0.0
    for j in range(3):
        # |d| <= max_position_error except on the step that diverges: the clip keeps its reward finite
        d = min(max(state[i, j] - ref[j], -limits[0]), limits[0])
        ep += d * d
    for j in range(3, 6):
        d = state[i, j] - ref[j]
        d = ssa_scalar(d)
        ea += d * d
    rew = -(weights[0] * ep + weights[1] * ea + weights[2] * effort)
    if bad:
        rew -= weights[3]
    return rew


@nb.njit(inline="always", **_JIT)
def _write_observation(i, state, ref, t, cfg, noise_block, step, obs):
    """Measured navigation state (+ noise), reference and time (layout :mod:`rov_gym.spaces`)."""
    noisy = cfg[C_NOISE] > 0.0
    kn = step % noise_block.shape[1]
    for j in range(NAV_STATES):
        if noisy:
            obs[i, OBS_ETA + j] = state[i, j] + cfg[C_NOISE_STD + j] * noise_block[i, kn, j]
        else:
            obs[i, OBS_ETA + j] = state[i, j]
    for j in range(OBS_REF_SIZE):
        obs[i, OBS_ETA_D + j] = ref[j]
    obs[i, OBS_T] = t


@nb.njit(inline="always", **_JIT)
def _write_info(i, state, ref, tau_req, tau_app, info):
    """The info row: true eta, nu, eta_d, requested and applied wrench (layout ``INFO_*``)."""
    for j in range(NAV_STATES):
        info[i, INFO_ETA + j] = state[i, j]
    for j in range(6):
        info[i, INFO_ETA_D + j] = ref[j]
        info[i, INFO_TAU_REQUEST + j] = tau_req[i, j]
        info[i, INFO_TAU_APPLIED + j] = tau_app[i, j]


@nb.njit(**_JIT)
def _control_range(lo, hi, active, action, cfg, mats, u_lim, act, state, u, faults, params, current, step_count,
                   ref_rows, noise_block, taus, flags, reward, obs, info):
    """Advance environments ``lo..hi-1`` with ``active[i]`` by one control period (see ``control_step_serial``),
    LANES environments at a time through the vectorised dynamics."""
    dt, n_sub, act_d = cfg[C_DT], int(cfg[C_NSUB]), cfg[C_ACT_D]
    limits, weights, scale = cfg[C_LIMITS:C_LIMITS + 3], cfg[C_WEIGHTS:C_WEIGHTS + 4], cfg[C_SCALE:C_SCALE + 6]
    pinv_t, alloc = mats[0], mats[1]
    u_min, u_max = u_lim[0], u_lim[1]
    order = act.shape[0]
    act_a, act_b, act_c = act[:, :order], act[:, order], act[:, order + 1]
    tau_req, tau_app = taus[0], taus[1]
    saturated, diverged, pitch_flag, truncated = flags[0], flags[1], flags[2], flags[3]
    ns = state.shape[1]
    n_ref = int(cfg[C_NSTEPS])
    ws, act_states, u_lanes = rk4_workspace(ns - NAV_STATES, u.shape[1])
    rows, effort, before = np.empty(LANES, dtype=np.int64), np.empty(LANES), np.empty((LANES, ns))
    ref = np.empty(OBS_REF_SIZE)
    for b0 in range(lo, hi, LANES):
        n = 0
        for i in range(b0, min(b0 + LANES, hi)):
            if active[i]:
                effort[n], saturated[i] = _thruster_commands(i, action, scale, pinv_t, u_min, u_max, faults,
                                                             tau_req, u)
                for j in range(ns):
                    before[n, j] = state[i, j]
                rows[n] = i
                n += 1
        rk4_lanes(rows, n, state, u, params, current, alloc, act_a, act_b, act_c, act_d, order, dt, n_sub,
                  ws, act_states, u_lanes)
        for m in range(n):
            i = rows[m]
            step_count[i] += 1
            _applied_wrench(i, state, u, alloc, act_c, act_d, order, tau_app)
            _load_reference(ref_rows, i, ref)
            bad, pitch = _divergence(i, state, ref, limits)
            diverged[i] = bad
            pitch_flag[i] = pitch
            truncated[i] = step_count[i] >= n_ref and not bad
            if bad:  # keep the last finite state
                for j in range(ns):
                    state[i, j] = before[m, j]
                for j in range(6):
                    tau_app[i, j] = 0.0
            reward[i] = _tracking_reward(i, state, ref, limits, weights, effort[m], bad)
            _write_observation(i, state, ref, step_count[i] * dt, cfg, noise_block, step_count[i], obs)
            _write_info(i, state, ref, tau_req, tau_app, info)


#: Threaded kernels split the environments into at most this many chunks, one ``prange`` iteration each.
THREAD_CHUNKS = 64


@nb.njit(inline="always", **_JIT)
def chunk_bounds(c, n, n_chunks):
    """Rows ``[lo, hi)`` of chunk ``c`` of ``n_chunks`` over ``n`` rows."""
    return c * n // n_chunks, (c + 1) * n // n_chunks


@nb.njit(**_JIT)
def _actions_finite(active, action):
    for i in range(action.shape[0]):
        if active[i]:
            for j in range(6):
                if not np.isfinite(action[i, j]):
                    return False
    return True


@nb.njit(**_JIT)
def control_step_serial(active, action, cfg, mats, u_lim, act, state, u, faults, params, current, step_count,
                        ref_rows, noise_block, taus, flags, reward, obs, info):
    """One control period for every environment with ``active[i]``.

    Action -> wrench -> thrusters (-> faults) -> RK4 -> divergence checks, reward and observation. Returns
    ``False``, changing nothing, if an active environment's action is not finite.

    ``ref_rows`` ``(N, 18)``: each environment's reference at its time after this step.
    Packed arguments: ``cfg`` (:func:`pack_step_config`), ``mats = [pinv_t, alloc]`` ``(2, 6, n_act)``,
    ``u_lim = [u_min, u_max]`` ``(2, n_act)``, ``act = [A | b | c]`` ``(order, order + 2)`` of the
    actuator dynamics; ``faults`` ``(N, FAULT_ROWS, n_act)`` (:func:`healthy_faults` for none);
    ``current`` ``(N, CURRENT_SIZE)`` the fluid velocity and acceleration in NED, held over the period;
    ``taus = [requested, applied]`` ``(2, N, 6)``; ``flags = [saturated, diverged, pitch_singular,
    truncated]`` ``(4, N)`` (truncated: at the scenario's duration and not diverged); ``info``
    ``(N, INFO_SIZE)``, the per-step data of ``info`` dicts.
    """
    if not _actions_finite(active, action):
        return False
    _control_range(0, state.shape[0], active, action, cfg, mats, u_lim, act, state, u, faults, params, current,
                   step_count, ref_rows, noise_block, taus, flags, reward, obs, info)
    return True


@nb.njit(parallel=True, **_JIT)
def control_step_parallel(active, action, cfg, mats, u_lim, act, state, u, faults, params, current, step_count,
                          ref_rows, noise_block, taus, flags, reward, obs, info):
    """As :func:`control_step_serial`, environments split in chunks across threads."""
    if not _actions_finite(active, action):
        return False
    n = state.shape[0]
    n_chunks = min(n, THREAD_CHUNKS)
    for c in nb.prange(n_chunks):
        lo, hi = chunk_bounds(c, n, n_chunks)
        _control_range(lo, hi, active, action, cfg, mats, u_lim, act, state, u, faults, params, current, step_count,
                       ref_rows, noise_block, taus, flags, reward, obs, info)
    return True


# ---------------------------------------------------------------------------------------------
# Kinematics, restoring and Coriolis forces for the controllers: the same formulas as the matrix forms
# in rov_gym.kinematics / rov_gym.kinetics, one row at a time. The ``*_row`` functions are public
# there (re-exported) for other compiled code: the controllers' kernels (agents/_kernels.py) inline
# them. (numba's on-disk cache keys a function on its own file only: after editing a row function
# here, clear agents/__pycache__ so that the controllers' kernels recompile.)


@nb.njit(inline="always", **_JIT)
def kinematic_terms_row(trig, nu, eta_dot_out, jdot_nu_out):
    """``J(eta) nu`` and the analytic ``J_dot(eta, nu) nu`` of one row (docs/model.md#kinematics); ``trig``: of eta."""
    cf, sf, ct, st, cp, sp = trig[0], trig[1], trig[2], trig[3], trig[4], trig[5]
    tt = st / ct
    r00, r01, r02 = cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st
    r10, r11, r12 = sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf
    r20, r21, r22 = -st, ct * sf, ct * cf
    u, v, w, p, q, r = nu[0], nu[1], nu[2], nu[3], nu[4], nu[5]
    eta_dot_out[0] = r00 * u + r01 * v + r02 * w
    eta_dot_out[1] = r10 * u + r11 * v + r12 * w
    eta_dot_out[2] = r20 * u + r21 * v + r22 * w
    dphi = p + (sf * q + cf * r) * tt
    dtheta = cf * q - sf * r
    eta_dot_out[3] = dphi
    eta_dot_out[4] = dtheta
    eta_dot_out[5] = (sf * q + cf * r) / ct
    # R_dot v = R S(omega) v = R (omega x v)
    ox, oy, oz = q * w - r * v, r * u - p * w, p * v - q * u
    jdot_nu_out[0] = r00 * ox + r01 * oy + r02 * oz
    jdot_nu_out[1] = r10 * ox + r11 * oy + r12 * oz
    jdot_nu_out[2] = r20 * ox + r21 * oy + r22 * oz
    c2 = ct * ct
    jdot_nu_out[3] = (dphi * cf * tt + dtheta * sf / c2) * q + (-dphi * sf * tt + dtheta * cf / c2) * r
    jdot_nu_out[4] = -dphi * sf * q - dphi * cf * r
    jdot_nu_out[5] = ((dphi * cf + dtheta * sf * tt) * q + (-dphi * sf + dtheta * cf * tt) * r) / ct


@nb.njit(inline="always", **_JIT)
def solve_jacobian_row(trig, x, out):
    """``J(eta)^{-1} x`` of one row: ``R^T`` for the linear part; ``T y = x`` solved by its structure.

    ``T = [[1, a, b], [0, cf, -sf], [0, sf/ct, cf/ct]]``: the lower 2x2 block (determinant
    ``1/ct``) by Cramer's rule, then back-substitution in the first row.
    """
    cf, sf, ct, st, cp, sp = trig[0], trig[1], trig[2], trig[3], trig[4], trig[5]
    r00, r01, r02 = cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st
    r10, r11, r12 = sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf
    r20, r21, r22 = -st, ct * sf, ct * cf
    x0, x1, x2 = x[0], x[1], x[2]
    out[0] = r00 * x0 + r10 * x1 + r20 * x2
    out[1] = r01 * x0 + r11 * x1 + r21 * x2
    out[2] = r02 * x0 + r12 * x1 + r22 * x2
    a3, a4, a5 = x[3], x[4], x[5]
    y1 = ct * (a4 * cf / ct + sf * a5)
    y2 = ct * (cf * a5 - sf / ct * a4)
    tt = st / ct
    out[3] = a3 - sf * tt * y1 - cf * tt * y2
    out[4] = y1
    out[5] = y2


@nb.njit(inline="always", **_JIT)
def coriolis_force_row(mass_matrix, nu, out):
    """``C(nu) nu = [w x a, v x a + w x b]``, ``a = M11 v + M12 w``, ``b = M21 v + M22 w``, of one row."""
    M = mass_matrix
    a0 = a1 = a2 = b0 = b1 = b2 = 0.0
    for j in range(6):
        a0 += M[0, j] * nu[j]
        a1 += M[1, j] * nu[j]
        a2 += M[2, j] * nu[j]
        b0 += M[3, j] * nu[j]
        b1 += M[4, j] * nu[j]
        b2 += M[5, j] * nu[j]
    u, v, w, p, q, r = nu[0], nu[1], nu[2], nu[3], nu[4], nu[5]
    out[0] = q * a2 - r * a1
    out[1] = r * a0 - p * a2
    out[2] = p * a1 - q * a0
    out[3] = (v * a2 - w * a1) + (q * b2 - r * b1)
    out[4] = (w * a0 - u * a2) + (r * b0 - p * b2)
    out[5] = (u * a1 - v * a0) + (p * b1 - q * b0)


@nb.njit(inline="always", **_JIT)
def restoring_force_row(trig, weight, buoyancy, r_g, r_b, out):
    """Gravity and buoyancy ``g(eta)`` of one row (Fossen's ``gvect``, eq. 4.6); ``trig`` of ``eta``."""
    cf, sf, ct, st = trig[0], trig[1], trig[2], trig[3]
    W, B = weight, buoyancy
    xg, yg, zg = r_g[0], r_g[1], r_g[2]
    xb, yb, zb = r_b[0], r_b[1], r_b[2]
    out[0] = (W - B) * st
    out[1] = -(W - B) * ct * sf
    out[2] = -(W - B) * ct * cf
    out[3] = -(yg * W - yb * B) * ct * cf + (zg * W - zb * B) * ct * sf
    out[4] = (zg * W - zb * B) * st + (xg * W - xb * B) * ct * cf
    out[5] = -(xg * W - xb * B) * ct * sf - (yg * W - yb * B) * st


@nb.njit(**_JIT)
def kinematic_terms(eta, nu, eta_dot_out, jdot_nu_out):
    """Rows of ``J(eta) nu`` and the analytic ``J_dot(eta, nu) nu`` (docs/model.md#kinematics)."""
    trig = np.empty(6)
    for i in range(eta.shape[0]):
        attitude_trig(eta[i], trig)
        kinematic_terms_row(trig, nu[i], eta_dot_out[i], jdot_nu_out[i])


@nb.njit(**_JIT)
def solve_jacobian_rows(eta, x, out):
    """Rows of ``J(eta)^{-1} x`` (see :func:`solve_jacobian_row`)."""
    trig = np.empty(6)
    for i in range(eta.shape[0]):
        attitude_trig(eta[i], trig)
        solve_jacobian_row(trig, x[i], out[i])


@nb.njit(**_JIT)
def coriolis_force_rows(mass_matrix, nu, out):
    """Rows of ``C(nu) nu`` (see :func:`coriolis_force_row`)."""
    for i in range(nu.shape[0]):
        coriolis_force_row(mass_matrix, nu[i], out[i])
