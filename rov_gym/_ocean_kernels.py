"""Compiled per-step code of the ocean and navigation models (:mod:`rov_gym.ocean`), per environment.

One batched call, :func:`ocean_step_serial` (or ``_parallel``), does a scenario's whole control period, per chunk of
environments:

* the thruster faults due start;
* the fluid stage (:func:`fluid_step_serial`): the Gauss-Markov current at the vehicle's depth and the wave
  orbital kinematics at its position, written into the fluid rows the vehicle's RK4 holds over the period;
* the vehicle's control step (:mod:`rov_gym._kernels`);
* the navigation stage: the sensors sample the true state (rates, latency ring buffer, noise, bias, dropouts),
  the navigation filter runs, and the observation and the ``info`` columns are written.

Randomness: each environment has its own generator state (``rng``, splitmix64, seeded at reset from the
environment's NumPy generator), so a run does not depend on how environments are batched. Normal draws use
Marsaglia and Tsang's ziggurat.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from rov_gym._kernels import (
    C_DT,
    CUR_ACCELERATION,
    CUR_VELOCITY,
    FAULT_GAIN,
    FAULT_STUCK,
    FAULT_STUCK_VALUE,
    NAV_STATES,
    NU0,
    THREAD_CHUNKS,
    _actions_finite,
    _control_range,
    _cos_sin_moved,
    _rotation,
    _to_body,
    attitude_trig,
    chunk_bounds,
    ssa_scalar,
)
from rov_gym.kernel_cache import VEHICLE_KERNELS_SOURCE, drop_stale_cache
from rov_gym.ocean import GRAVITY
from rov_gym.spaces import OBS_ETA, OBS_NU

drop_stale_cache(__file__, [VEHICLE_KERNELS_SOURCE])  # it inlines the vehicle step

_JIT = dict(nogil=True, cache=True, fastmath=False, error_model="numpy")
#: Environments per chunk of the whole ocean step (every stage over a chunk before the next chunk).
OCEAN_CHUNK = 64

# ------------------------------------------------------------------ layouts
# current configuration (cur_cfg)
CC_ON, CC_A, CC_B, CC_PROFILE, CC_DEPTH, CC_EXPONENT, CC_UPDATE_STEPS = 0, 1, 4, 7, 8, 9, 10
CC_SIZE = 11
# per-environment current data (cur_env): mean, lower bound, upper bound of [V, alpha, beta]; the NED current
# held since its last update
CE_MEAN, CE_LO, CE_HI, CE_HELD = 0, 3, 6, 9
CE_SIZE = 12
# wave configuration (wave_cfg) and components (waves: N x n_components x WC_SIZE)
WV_ON, WV_UPDATE_STEPS = 0, 1
WV_SIZE = 2
WC_AMP, WC_OMEGA, WC_K, WC_KCOS, WC_KSIN, WC_COS, WC_SIN, WC_PHASE = 0, 1, 2, 3, 4, 5, 6, 7
WC_SIZE = 8
# per-environment wave state (wave_state): velocity (3), acceleration (3), time of that evaluation
WS_VEL, WS_ACC, WS_TIME = 0, 3, 6
WS_SIZE = 7
# sensors (rows of sens_cfg, in the order of rov_gym.ocean.SENSOR_NAMES)
S_AHRS, S_GYRO, S_DVL, S_DEPTH, S_USBL, S_ACCEL = 0, 1, 2, 3, 4, 5
N_SENSORS = 6
#: A row of the truth ring: the navigation state ``[eta, nu]``, its NED velocity (3) and the specific force over the
#: step that ended there (body, 3).
T_VNED, T_FORCE = NAV_STATES, NAV_STATES + 3
TRUTH_ROW = NAV_STATES + 6
SC_ON, SC_PERIOD, SC_LATENCY, SC_NOISE, SC_BIAS_DECAY, SC_BIAS_INNOV = 0, 1, 2, 3, 6, 7
SC_DROPOUT, SC_P_ENTER, SC_P_LEAVE, SC_MAX_ALT, SC_RANGE_NOISE, SC_OUTLIER_P, SC_OUTLIER_STD, SC_BIAS0 = (
    10, 11, 12, 13, 14, 15, 16, 17)
SC_SIZE = 20
DROP_NONE, DROP_IID, DROP_BURST = 0, 1, 2
# navigation configuration (nav_cfg)
# NC_HEADING_PSD: spectral density of the random walk of the AHRS heading bias the filter estimates (rad^2/s);
# NC_ACCELEROMETER, NC_HEADING_BIAS: 1 to predict with the accelerometer / to estimate the heading bias (ablations: 0)
NC_MODE, NC_DEPTH, NC_ACCEL_PSD, NC_GATE, NC_DT, NC_HEADING_PSD, NC_ACCELEROMETER, NC_HEADING_BIAS = range(8)
NC_SIZE = 8
MODE_TRUE_NOISE, MODE_RAW, MODE_ESTIMATOR = 0, 1, 2
# estimate (est): position NED, velocity NED, attitude (AHRS-referenced: it carries the AHRS heading bias), gyro
# bias of the Euler-angle rates (beta = T(Theta) b); E_TRIG: cos/sin of that attitude (6); E_REJECTED: USBL fixes
# rejected in a row; E_HEADING: the estimated AHRS heading bias d (the observed heading is psi - d); E_PH: covariance
# (5 x 5, row-major) of the horizontal filter [x, y, v_x, v_y, d]; E_GYRO: the last gyro sample (the attitude
# prediction's trapezoid). Two-state covariances (est_P, rows [P00, P01, P11]): the vertical filter
# [z, v_z] (row 0), then phi, theta, psi angle / gyro bias (rows 1-3).
E_POS, E_VEL, E_ATT, E_BIAS, E_TRIG, E_REJECTED, E_HEADING, E_PH = 0, 3, 6, 9, 12, 18, 19, 20
E_GYRO = 45
EST_SIZE = 48
P_VERTICAL, P_ATT = 0, 1
P_ROWS = 4
# the filter's working state x (7): the horizontal filter, then the vertical one
X_PX, X_PY, X_VX, X_VY, X_HEADING, X_PZ, X_VZ = 0, 1, 2, 3, 4, 5, 6
N_X, N_H = 7, 5
#: After this many USBL fixes in a row fail the gate, the next one is applied ungated (the gate must not lock
#: out a filter that has drifted away).
MAX_REJECTED = 3
# estimator history (hist: N x ring x HIST_SIZE), a ring over the DVL's and the depth's latency: the working state
# x after each step and the cosines and sines of the step's estimated attitude
H_X, H_TRIG = 0, N_X
HIST_SIZE = N_X + 6
# one step's DVL (NED) and depth measurements, shifted to the step (a scratch row)
M_DVL, M_DVL_OK, M_DEPTH, M_DEPTH_OK = 0, 3, 4, 5
M_SIZE = 6
# USBL fixes in flight (fix: N x (N_X + 3 n + 1 + FM_SIZE) x 3 n, n slots; the fix measured at step s uses slot
# (s // period) % n, its clone of the position [x_s, y_s, z_s] the columns 3 slot ... 3 slot + 2). Rows: F_C (N_X rows):
# Cov(x_k, clone), rows in the order of the working state x; F_S (3 n rows): Cov(clone, clone); F_X (1 row): the
# clone's estimate given the measurements so far; F_META (FM_SIZE rows, column slot): the measurement step s (-1: no
# fix in flight), the filtered position at s and its variances (the gate's)
FM_STEP, FM_GATE_X, FM_GATE_VAR = 0, 1, 4
FM_SIZE = 7
F_C = 0
# info columns (icol): start of each block, -1 if absent
IC_CURRENT, IC_WAVE, IC_RAW_ETA, IC_RAW_NU, IC_VALID, IC_VARIANCE, IC_FAULT = 0, 1, 2, 3, 4, 5, 6
IC_SIZE = 7

# ------------------------------------------------------------------ packed arrays
#: The float64 arrays of :class:`rov_gym.ocean_sim.OceanRuntime`, in this order in one buffer ``store``, with their
#: number of dimensions: a compiled call unboxes each argument (about 0.1 us each, a tenth of a single environment's
#: step), so the step takes ``store`` and its ``layout`` (rows ``[offset, d0, d1, d2]``) instead of 18 arrays.
PACKED_ARRAYS = (("cur_cfg", 1), ("cur_env", 2), ("cur_x", 2), ("wave_cfg", 1), ("waves", 3), ("wave_state", 2),
                 ("nav_cfg", 1), ("sens_cfg", 2), ("truth", 3), ("bias", 3), ("held", 3), ("valid", 2), ("bad", 2),
                 ("est", 2), ("est_P", 3), ("hist", 3), ("fix", 3), ("fault_loss", 2))


# ------------------------------------------------------------------ random numbers
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_TWO_M53 = 1.0 / 9007199254740992.0


# Each draw takes the stream's state ``s`` (a uint64) and returns the new one: a kernel loads ``rng[i]`` once, draws
# through a local and stores it back, so the state stays in a register (a store to any other array may alias
# ``rng``, and through memory the draws cost 4 times as much). ``normal(rng, i)``/``uniform(rng, i)``: one draw.
@nb.njit(inline="always", **_JIT)
def _mix64(s):
    """splitmix64's output function (Steele, Lea and Flood 2014) of the state ``s``."""
    z = (s ^ (s >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


@nb.njit(inline="always", **_JIT)
def uniform_draw(s):
    """Uniform in ``[0, 1)`` (53 random bits) and the stream's next state."""
    s = s + _GOLDEN
    return float(_mix64(s) >> _S11) * _TWO_M53, s


_ZIG_R = 3.6541528853610088  # where the base strip's tail starts (NumPy's 256-strip ziggurat)


def _ziggurat_tables(n_layers: int = 256, r: float = _ZIG_R, v: float = 0.00492867323399,
                     bits: int = 52) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Marsaglia and Tsang's (2000) ziggurat for ``exp(-x^2/2)``: ``n_layers`` strips of area ``v``, the base strip
    ending at ``r`` with the tail; ``k`` the fast-acceptance bounds on a ``bits``-bit integer, ``w`` its scale per
    strip, ``f`` the density at the strip edges (their ``zigset``, with NumPy's 256 strips and 52-bit mantissa)."""
    m = 2.0**bits
    k, w, f = np.zeros(n_layers, np.uint64), np.zeros(n_layers), np.zeros(n_layers)
    dn = tn = r
    q = v / np.exp(-0.5 * dn * dn)
    k[0] = np.uint64((dn / q) * m)
    w[0], w[-1] = q / m, dn / m
    f[0], f[-1] = 1.0, np.exp(-0.5 * dn * dn)
    for i in range(n_layers - 2, 0, -1):
        dn = np.sqrt(-2.0 * np.log(v / dn + np.exp(-0.5 * dn * dn)))
        k[i + 1] = np.uint64((dn / tn) * m)
        tn = dn
        f[i] = np.exp(-0.5 * dn * dn)
        w[i] = dn / m
    return k, w, f


_ZIG_K, _ZIG_W, _ZIG_F = _ziggurat_tables()
_M8, _M52 = np.uint64(0xFF), np.uint64(0x000FFFFFFFFFFFFF)
_S8, _S9, _ONE = np.uint64(8), np.uint64(9), np.uint64(1)


@nb.njit(inline="always", **_JIT)
def _signed(bits, x):
    """``x``, negated if bit 8 of ``bits`` is set, without a branch (the sign is a coin flip: a branch on it is
    mispredicted half the time)."""
    return x * (1.0 - 2.0 * float((bits >> _S8) & _ONE))


@nb.njit(**_JIT)
def _normal_rejected(s, bits):
    """The ziggurat's slow path from a draw ``bits`` outside its strip's fast-acceptance bound (1.5 % of the
    draws): the wedge test, the tail beyond ``r`` (Marsaglia's exponential method), or a fresh draw."""
    while True:
        layer = int(bits & _M8)
        mag = (bits >> _S9) & _M52
        x = float(mag) * _ZIG_W[layer]
        if mag < _ZIG_K[layer]:
            return _signed(bits, x), s
        if layer == 0:
            while True:  # the tail beyond r
                u, s = uniform_draw(s)
                xx = -np.log1p(-u) / _ZIG_R
                u, s = uniform_draw(s)
                yy = -np.log1p(-u)
                if yy + yy > xx * xx:
                    return _signed(bits, _ZIG_R + xx), s
        u, s = uniform_draw(s)
        if (_ZIG_F[layer - 1] - _ZIG_F[layer]) * u + _ZIG_F[layer] < np.exp(-0.5 * x * x):
            return _signed(bits, x), s
        s = s + _GOLDEN
        bits = _mix64(s)


@nb.njit(inline="always", **_JIT)
def normal_draw(s):
    """Standard normal by the ziggurat (:func:`_ziggurat_tables`) and the stream's next state: one 64-bit draw
    (strip, sign, 52-bit abscissa) returns in 98.5 % of the calls; the rest take :func:`_normal_rejected`."""
    s = s + _GOLDEN
    bits = _mix64(s)
    layer = int(bits & _M8)
    mag = (bits >> _S9) & _M52
    if mag < _ZIG_K[layer]:
        return _signed(bits, float(mag) * _ZIG_W[layer]), s
    return _normal_rejected(s, bits)


@nb.njit(inline="always", **_JIT)
def normal(rng, i):
    """One standard normal of environment ``i``'s stream ``rng[i]``."""
    x, rng[i] = normal_draw(rng[i])
    return x


@nb.njit(inline="always", **_JIT)
def uniform(rng, i):
    """One uniform in ``[0, 1)`` of environment ``i``'s stream ``rng[i]``."""
    u, rng[i] = uniform_draw(rng[i])
    return u


@nb.njit(**_JIT)
def draw_normals(rng, i, n):
    """``n`` standard normals of environment ``i``'s stream (tests)."""
    out = np.empty(n)
    s = rng[i]
    for k in range(n):
        out[k], s = normal_draw(s)
    rng[i] = s
    return out


# ------------------------------------------------------------------ fluid: current and waves
@nb.njit(inline="always", **_JIT)
def _depth_factor(z, profile, water_depth, exponent):
    """:func:`rov_gym.ocean.depth_factor` of one depth."""
    if profile == 0:
        return 1.0
    rel = min(max((water_depth - z) / water_depth, 0.0), 1.0)
    return rel if profile == 1 else rel**exponent


@nb.njit(inline="always", **_JIT)
def _current_row(i, cur_cfg, cur_env, cur_x, z, rng, out):
    """NED current at depth ``z`` into ``out[:3]``; then one exact Gauss-Markov step of ``[V, alpha, beta]``."""
    f = _depth_factor(z, int(cur_cfg[CC_PROFILE]), cur_cfg[CC_DEPTH], cur_cfg[CC_EXPONENT])
    speed, alpha, beta = cur_x[i, 0] * f, cur_x[i, 1], cur_x[i, 2]
    ca, cb = np.cos(alpha), np.cos(beta)
    out[0] = speed * ca * cb
    out[1] = speed * np.sin(beta)
    out[2] = speed * np.sin(alpha) * cb
    for j in range(3):
        mean = cur_env[i, CE_MEAN + j]
        x = mean + cur_cfg[CC_A + j] * (cur_x[i, j] - mean) + cur_cfg[CC_B + j] * normal(rng, i)
        cur_x[i, j] = min(max(x, cur_env[i, CE_LO + j]), cur_env[i, CE_HI + j])


@nb.njit(inline="always", **_JIT)
def _orbital_row(comps, x, y, z, t, out):
    """:func:`rov_gym.ocean.orbital_kinematics` of one environment: velocity ``out[:3]``, acceleration ``out[3:]``."""
    for j in range(6):
        out[j] = 0.0
    zz = max(z, 0.0)
    for c in range(comps.shape[0]):
        w = comps[c, WC_OMEGA]
        theta = comps[c, WC_KCOS] * x + comps[c, WC_KSIN] * y - w * t + comps[c, WC_PHASE]
        amp = w * comps[c, WC_AMP] * np.exp(-comps[c, WC_K] * zz)
        ct, st = np.cos(theta), np.sin(theta)
        h, ha = amp * ct, w * amp * st
        out[0] += h * comps[c, WC_COS]
        out[1] += h * comps[c, WC_SIN]
        out[2] -= amp * st
        out[3] += ha * comps[c, WC_COS]
        out[4] += ha * comps[c, WC_SIN]
        out[5] += w * h


@nb.njit(**_JIT)
def orbital_rows(comps, pos, t, out):
    """Orbital velocity and acceleration ``(N, 6)`` of components ``(N, n, WC_SIZE)`` at positions ``(N, 3)``."""
    for i in range(pos.shape[0]):
        _orbital_row(comps[i], pos[i, 0], pos[i, 1], pos[i, 2], t, out[i])


@nb.njit(**_JIT)
def _fluid_range(lo, hi, active, step_count, state, dt, cur_cfg, cur_env, cur_x, wave_cfg, waves, wave_state,
                 rng, base, fluid, icol, info):
    cur = np.zeros(3)
    kin = np.empty(6)
    upd = int(wave_cfg[WV_UPDATE_STEPS])
    cur_upd = int(cur_cfg[CC_UPDATE_STEPS])
    for i in range(lo, hi):
        if not active[i]:
            continue
        if cur_cfg[CC_ON] > 0.0:
            if step_count[i] % cur_upd == 0:
                _current_row(i, cur_cfg, cur_env, cur_x, state[i, 2], rng, cur)
                for j in range(3):
                    cur_env[i, CE_HELD + j] = cur[j]
            for j in range(3):
                cur[j] = cur_env[i, CE_HELD + j]
        t_mid = (step_count[i] + 0.5) * dt
        for j in range(3):
            fluid[i, CUR_VELOCITY + j] = base[i, j] + cur[j]
            fluid[i, CUR_ACCELERATION + j] = 0.0
        if icol[IC_CURRENT] >= 0:
            for j in range(3):
                info[i, icol[IC_CURRENT] + j] = cur[j]
        if wave_cfg[WV_ON] <= 0.0:
            if icol[IC_WAVE] >= 0:  # every column of a (recycled) info row is written on every step
                for j in range(3):
                    info[i, icol[IC_WAVE] + j] = 0.0
        else:
            if step_count[i] % upd == 0:
                t0 = step_count[i] * dt
                _orbital_row(waves[i], state[i, 0], state[i, 1], state[i, 2], t0, kin)
                for j in range(6):
                    wave_state[i, j] = kin[j]
                wave_state[i, WS_TIME] = t0
            lag = t_mid - wave_state[i, WS_TIME]
            for j in range(3):
                v = wave_state[i, WS_VEL + j] + lag * wave_state[i, WS_ACC + j]  # first-order hold
                fluid[i, CUR_VELOCITY + j] += v
                fluid[i, CUR_ACCELERATION + j] = wave_state[i, WS_ACC + j]
                if icol[IC_WAVE] >= 0:
                    info[i, icol[IC_WAVE] + j] = v


@nb.njit(**_JIT)
def fluid_step_serial(active, step_count, state, dt, cur_cfg, cur_env, cur_x, wave_cfg, waves, wave_state, rng,
                      base, fluid, icol, info):
    """Fluid rows ``(N, 6)`` (velocity, acceleration in NED) of the coming control period at each vehicle.

    Every ``CC_UPDATE_STEPS`` periods the current is set to the Gauss-Markov state, scaled by the depth
    profile at the vehicle's depth, and the state is stepped over that many periods (exact discrete
    equivalent); it is held in between. The waves' orbital
    kinematics are evaluated exactly at the vehicle's position every ``WV_UPDATE_STEPS`` periods; the velocity
    is extrapolated to the middle of each period with the acceleration, the acceleration held (zero-order hold
    over the period in the RK4). ``base`` ``(N, 3)``: the scenario's own current (NED), added. ``info`` gets
    the current and wave velocity (columns ``icol``).
    """
    _fluid_range(0, state.shape[0], active, step_count, state, dt, cur_cfg, cur_env, cur_x, wave_cfg, waves,
                 wave_state, rng, base, fluid, icol, info)


# ------------------------------------------------------------------ sensors
@nb.njit(inline="always", **_JIT)
def _axes(s):
    return 1 if s == S_DEPTH else 3


@nb.njit(inline="always", **_JIT)
def _truth_index(s):
    """Index in the navigation state ``[eta, nu]`` of the first quantity sensor ``s`` measures."""
    if s == S_AHRS:
        return 3
    if s == S_GYRO:
        return NU0 + 3
    if s == S_DVL:
        return NU0
    if s == S_DEPTH:
        return 2
    if s == S_ACCEL:
        return T_FORCE
    return 0


@nb.njit(**_JIT)
def _sample(due, n_due, truth, sens_cfg, water_depth, bias, held, valid, bad, rng, initial):
    """For each of the first ``n_due`` rows ``[i, s, r]`` of ``due``: measure row ``r`` of environment ``i``'s
    truth ring with sensor ``s`` (bias step, noise, outliers, dropouts) and update held/valid.

    ``initial``: the fixes at reset (always valid, no outlier, the bias drawn from its initial distribution). One
    call measures every sample due: an array passed into a function, inlined or not, costs two atomic
    reference-count updates per call, 30 % of the sensors' time when it was called per sample. Arrays are indexed,
    never sliced (a view costs the same two updates).
    """
    for q in range(n_due):
        i, s, r = due[q, 0], due[q, 1], due[q, 2]
        n_ax = _axes(s)
        st = rng[i]  # the stream's state, in a register until it is stored back (see normal_draw)
        for j in range(n_ax):
            if initial:
                g, st = normal_draw(st)
                bias[i, s, j] = sens_cfg[s, SC_BIAS0 + j] * g
            elif sens_cfg[s, SC_BIAS_INNOV + j] > 0.0:
                g, st = normal_draw(st)
                bias[i, s, j] = sens_cfg[s, SC_BIAS_DECAY] * bias[i, s, j] + sens_cfg[s, SC_BIAS_INNOV + j] * g
        lost = False
        if not initial:
            kind = int(sens_cfg[s, SC_DROPOUT])
            if kind == DROP_IID:
                u, st = uniform_draw(st)
                lost = u < sens_cfg[s, SC_P_ENTER]
            elif kind == DROP_BURST:
                u, st = uniform_draw(st)
                bad[i, s] = (u >= sens_cfg[s, SC_P_LEAVE]) if bad[i, s] > 0.0 else (u < sens_cfg[s, SC_P_ENTER])
                lost = bad[i, s] > 0.0
        if s == S_DVL and water_depth - truth[i, r, 2] > sens_cfg[s, SC_MAX_ALT]:
            lost = True  # no bottom lock
        if lost:
            valid[i, s] = 0.0
            rng[i] = st
            continue
        valid[i, s] = 1.0
        extra = 0.0
        if s == S_USBL:
            t0, t1, t2 = truth[i, r, 0], truth[i, r, 1], truth[i, r, 2]
            extra = sens_cfg[s, SC_RANGE_NOISE] * np.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
        outlier = False
        if s == S_USBL and not initial and sens_cfg[s, SC_OUTLIER_P] > 0.0:
            u, st = uniform_draw(st)
            outlier = u < sens_cfg[s, SC_OUTLIER_P]
        base = _truth_index(s)
        for j in range(n_ax):
            noise = sens_cfg[s, SC_NOISE + j]
            # sqrt(fl(n^2)) is |n| exactly in binary floating point: the common case skips the root
            sd = abs(noise) if extra == 0.0 else np.sqrt(noise * noise + extra * extra)
            g, st = normal_draw(st)
            v = truth[i, r, base + j] + bias[i, s, j] + sd * g
            if outlier:
                g, st = normal_draw(st)
                v += sens_cfg[s, SC_OUTLIER_STD] * g
            held[i, s, j] = v
        rng[i] = st


@nb.njit(inline="always", **_JIT)
def _write_truth(truth, i, r, r_before, state, h, start, trig):
    """Row ``r`` of environment ``i``'s truth ring: ``[eta, nu]`` of ``state[i]``, its NED velocity, and the
    specific force in the body frame ``f = R(Theta)^T (a - g e_z)``, ``a`` the mean NED acceleration since row
    ``r_before`` (what an IMU's integrated delta-velocity gives); ``start``: the first row of an episode
    (``a = 0``); ``trig``: scratch (6)."""
    for j in range(NAV_STATES):
        truth[i, r, j] = state[i, j]
    attitude_trig(state[i], trig)
    v = _rotate(trig, state[i, NU0], state[i, NU0 + 1], state[i, NU0 + 2], False)
    a0 = 0.0 if start else (v[0] - truth[i, r_before, T_VNED]) / h
    a1 = 0.0 if start else (v[1] - truth[i, r_before, T_VNED + 1]) / h
    a2 = 0.0 if start else (v[2] - truth[i, r_before, T_VNED + 2]) / h
    for j in range(3):
        truth[i, r, T_VNED + j] = v[j]
    f = _rotate(trig, a0, a1, a2 - GRAVITY, True)
    for j in range(3):
        truth[i, r, T_FORCE + j] = f[j]


# ------------------------------------------------------------------ estimator
@nb.njit(inline="always", **_JIT)
def _ned_acceleration(trig, f0, f1, f2, out):
    """``a = R(Theta_hat) f + g e_z``: the NED acceleration from the accelerometer's specific force ``f``."""
    a = _rotate(trig, f0, f1, f2, False)
    out[0], out[1], out[2] = a[0], a[1], a[2] + GRAVITY


@nb.njit(inline="always", **_JIT)
def _shear_columns(P, h, f0, f1, f2, f3, rows):
    """``P <- F P`` (``rows``) or ``P <- P F^T`` with ``F = I`` but ``F[0,2] = F[1,3] = h``, ``F[0..3, 4] = f0..f3``
    (in place: rows 0, 1 first, they read the old rows 2-4)."""
    for c in range(N_H):
        if rows:
            P[0, c] += h * P[2, c] + f0 * P[4, c]
            P[1, c] += h * P[3, c] + f1 * P[4, c]
            P[2, c] += f2 * P[4, c]
            P[3, c] += f3 * P[4, c]
        else:
            P[c, 0] += h * P[c, 2] + f0 * P[c, 4]
            P[c, 1] += h * P[c, 3] + f1 * P[c, 4]
            P[c, 2] += f2 * P[c, 4]
            P[c, 3] += f3 * P[c, 4]


@nb.njit(**_JIT)
def _predict(x, P, Pv, h, q, q_heading, acc):
    """One step of both position filters with the accelerometer's NED acceleration ``acc`` (rotated with the
    AHRS-referenced attitude) as input.

    Horizontal ``[x, y, v_x, v_y, d]``: ``a = R_z(-d) acc``, ``p <- p + h v + h^2/2 a``, ``v <- v + h a``, ``d`` a
    random walk; ``P <- F P F^T + Q`` with ``dv/dd = -h J a`` (``J = [[0, -1], [1, 0]]``), ``dp/dd = -h^2/2 J a``.
    Vertical ``[z, v_z]`` alike without ``d``. ``Q``: white acceleration error of density ``q`` per axis
    (``q [[h^3/3, h^2/2], [h^2/2, h]]``), ``q_heading h`` on ``d``. Returns ``F``'s ``d`` column (``f0 .. f3``).
    """
    c, s = np.cos(x[X_HEADING]), np.sin(x[X_HEADING])
    ax, ay = c * acc[0] + s * acc[1], -s * acc[0] + c * acc[1]
    x[X_PX] += h * x[X_VX] + 0.5 * h * h * ax
    x[X_PY] += h * x[X_VY] + 0.5 * h * h * ay
    x[X_VX] += h * ax
    x[X_VY] += h * ay
    f0, f1, f2, f3 = 0.5 * h * h * ay, -0.5 * h * h * ax, h * ay, -h * ax
    _shear_columns(P, h, f0, f1, f2, f3, True)
    _shear_columns(P, h, f0, f1, f2, f3, False)
    q00, q01, q11 = q * h * h * h / 3.0, 0.5 * q * h * h, q * h
    for a in range(2):
        P[a, a] += q00
        P[a, 2 + a] += q01
        P[2 + a, a] += q01
        P[2 + a, 2 + a] += q11
    P[4, 4] += q_heading * h
    x[X_PZ] += h * x[X_VZ] + 0.5 * h * h * acc[2]
    x[X_VZ] += h * acc[2]
    p00, p01, p11 = Pv[0], Pv[1], Pv[2]
    Pv[0] = p00 + 2.0 * h * p01 + h * h * p11 + q00
    Pv[1] = p01 + h * p11 + q01
    Pv[2] = p11 + q11
    return f0, f1, f2, f3


@nb.njit(inline="always", **_JIT)
def _fix_rows(fix_i):
    """Columns ``3 n`` and the first rows of ``Cov(clone, clone)``, the clone estimate and the slots' data in
    ``fix_i`` (layout ``F_*``)."""
    n3 = fix_i.shape[1]
    return n3, F_C + N_X, F_C + N_X + n3, F_C + N_X + n3 + 1


@nb.njit(inline="always", **_JIT)
def _fixes_in_flight(fix_i):
    f_meta = _fix_rows(fix_i)[3]
    for j in range(fix_i.shape[1] // 3):
        if fix_i[f_meta + FM_STEP, j] >= 0.0:
            return True
    return False


@nb.njit(**_JIT)
def _clone_predict(fix_i, h, f0, f1, f2, f3):
    """``Cov(x_k, clone) <- F Cov(x_k, clone)`` (the prediction's ``F``; the new process noise is not correlated
    with the clone)."""
    for c in range(fix_i.shape[1]):
        d = fix_i[F_C + X_HEADING, c]
        fix_i[F_C + X_PX, c] += h * fix_i[F_C + X_VX, c] + f0 * d
        fix_i[F_C + X_PY, c] += h * fix_i[F_C + X_VY, c] + f1 * d
        fix_i[F_C + X_VX, c] += f2 * d
        fix_i[F_C + X_VY, c] += f3 * d
        fix_i[F_C + X_PZ, c] += h * fix_i[F_C + X_VZ, c]


@nb.njit(**_JIT)
def _clone_update(fix_i, c0, c4, first, count, ph, innov, s, w):
    """The clones' share of a scalar update of the working state observing ``x[c0] + c4 d``: with
    ``w = Cov(H x_k, clone)``, ``clone_hat += w innov / s``, ``Cov(clone) -= w w^T / s`` and
    ``Cov(x_k, clone) -= (P H^T) w^T / s``; ``ph``: ``P H^T`` of rows ``first .. first + count`` (the filter
    observed); ``w``: scratch (3 n). Columns of slots not in flight are carried along (never read)."""
    for c in range(fix_i.shape[1]):
        w[c] = fix_i[F_C + c0, c] + c4 * fix_i[F_C + X_HEADING, c]
    _clones_share(fix_i, w, ph, first, count, innov, s)


@nb.njit(inline="always", **_JIT)
def _clones_share(fix_i, w, cov_rows, first, count, innov, s):
    """A scalar update's effect on the clones, ``w = Cov(observed, clone)`` and ``cov_rows = Cov(x_k[first ..
    first + count], observed)``: ``clone_hat += w innov / s``, ``Cov(clone) -= w w^T / s``,
    ``Cov(x_k, clone) -= cov_rows w^T / s``."""
    n3, f_s, f_x, _ = _fix_rows(fix_i)
    for c in range(n3):
        g = w[c] / s
        fix_i[f_x, c] += g * innov
        for c2 in range(n3):
            fix_i[f_s + c, c2] -= g * w[c2]
        for a in range(count):
            fix_i[F_C + first + a, c] -= cov_rows[a] * g


@nb.njit(**_JIT)
def _update_horizontal(x, P, c0, c4, innov, r, ph, fix_i, in_flight, w):
    """Scalar Kalman update of the horizontal filter observing ``x[c0] + c4 d`` (``H = e_c0 + c4 e_4``) with
    innovation ``innov`` and variance ``r``, the USBL clones in flight included; ``ph``: scratch (5)."""
    for a in range(N_H):
        ph[a] = P[a, c0] + c4 * P[a, 4]
    s = ph[c0] + c4 * ph[4] + r
    if in_flight:
        _clone_update(fix_i, c0, c4, X_PX, N_H, ph, innov, s, w)
    for a in range(N_H):
        x[a] += ph[a] / s * innov
    for a in range(N_H):
        for b in range(N_H):
            P[a, b] -= ph[a] * ph[b] / s


@nb.njit(**_JIT)
def _update_vertical(x, Pv, which, z, r, fix_i, in_flight, w, ph):
    """Scalar Kalman update of the vertical filter ``[z, v_z]`` observing its state ``which`` (0, 1), the USBL
    clones in flight included; ``ph``: scratch (2)."""
    p00, p01, p11 = Pv[0], Pv[1], Pv[2]
    if which == 0:
        s = p00 + r
        ph[0], ph[1] = p00, p01
        innov = z - x[X_PZ]
    else:
        s = p11 + r
        ph[0], ph[1] = p01, p11
        innov = z - x[X_VZ]
    if in_flight:
        _clone_update(fix_i, X_PZ + which, 0.0, X_PZ, 2, ph, innov, s, w)
    k0, k1 = ph[0] / s, ph[1] / s
    if which == 0:
        Pv[0], Pv[1], Pv[2] = p00 - k0 * p00, p01 - k0 * p01, p11 - k1 * p01
    else:
        Pv[0], Pv[1], Pv[2] = p00 - k0 * p01, p01 - k0 * p11, p11 - k1 * p11
    x[X_PZ] += k0 * innov
    x[X_VZ] += k1 * innov


@nb.njit(**_JIT)
def _position_measurements(x, P, Pv, m, r_dvl, r_depth, var_heading, ph, fix_i, w):
    """Apply one step's DVL (NED, rotated with the AHRS-referenced attitude) and depth measurements ``m``
    (layout ``M_*``; the caller calls it on a step with either); the USBL clones in flight (``fix_i``) take their
    share.

    The DVL's horizontal velocity turned by ``-d`` is ``v + (d_true - d) J v``: ``H = [0, 0, 1, 0, -v_y]`` and
    ``[0, 0, 0, 1, v_x]``; its variance adds the white heading noise of the attitude filter (``var_heading |v_h|^2``).
    """
    in_flight = _fixes_in_flight(fix_i)
    if m[M_DVL_OK] > 0.0:
        c, s = np.cos(x[X_HEADING]), np.sin(x[X_HEADING])
        zx, zy = c * m[M_DVL] + s * m[M_DVL + 1], -s * m[M_DVL] + c * m[M_DVL + 1]
        r_h = r_dvl + var_heading * (zx * zx + zy * zy)
        _update_horizontal(x, P, X_VX, -x[X_VY], zx - x[X_VX], r_h, ph, fix_i, in_flight, w)
        _update_horizontal(x, P, X_VY, x[X_VX], zy - x[X_VY], r_h, ph, fix_i, in_flight, w)
        _update_vertical(x, Pv, 1, m[M_DVL + 2], r_dvl, fix_i, in_flight, w, ph)
    if m[M_DEPTH_OK] > 0.0:
        _update_vertical(x, Pv, 0, m[M_DEPTH], r_depth, fix_i, in_flight, w, ph)


@nb.njit(**_JIT)
def _clone_open(fix_i, slot, k, x, P, Pv):
    """Start the clone of slot ``slot`` at step ``k`` (the fix measured now): ``clone = [x, y, z]`` of the
    posterior, ``Cov(x_k, clone)`` its columns of ``P``, ``Cov(clone, other clones)`` the other clones' rows."""
    n3, f_s, f_x, f_meta = _fix_rows(fix_i)
    rows = (X_PX, X_PY, X_PZ)
    for a in range(3):
        c = 3 * slot + a
        for c2 in range(n3):
            if c2 // 3 != slot:
                fix_i[f_s + c, c2] = fix_i[F_C + rows[a], c2]
                fix_i[f_s + c2, c] = fix_i[F_C + rows[a], c2]
        for b in range(N_X):
            fix_i[F_C + b, c] = 0.0
    for a in range(2):
        for b in range(N_H):
            fix_i[F_C + b, 3 * slot + a] = P[b, a]
        for b in range(2):
            fix_i[f_s + 3 * slot + a, 3 * slot + b] = P[a, b]
        fix_i[f_s + 3 * slot + a, 3 * slot + 2] = 0.0
        fix_i[f_s + 3 * slot + 2, 3 * slot + a] = 0.0
    fix_i[F_C + X_PZ, 3 * slot + 2], fix_i[F_C + X_VZ, 3 * slot + 2] = Pv[0], Pv[1]
    fix_i[f_s + 3 * slot + 2, 3 * slot + 2] = Pv[0]
    variances = (P[0, 0], P[1, 1], Pv[0])
    fix_i[f_meta + FM_STEP, slot] = k
    for a in range(3):
        fix_i[f_x, 3 * slot + a] = x[rows[a]]
        fix_i[f_meta + FM_GATE_X + a, slot] = x[rows[a]]
        fix_i[f_meta + FM_GATE_VAR + a, slot] = variances[a]


@nb.njit(**_JIT)
def _clone_fix(fix_i, slot, z, r, x, P, Pv, v, w):
    """Apply the USBL fix ``z`` (variances ``r``) of the clone in ``slot``: per axis a scalar update of the state
    ``[x_k, clones]`` observing the clone's coordinate, ``s = var(clone_a) + r_a``, ``innov = z_a - clone_hat_a``:
    ``x_k += Cov(x_k, clone_a) innov / s``, ``P -= Cov(x_k, clone_a) Cov(x_k, clone_a)^T / s``, and the clones'
    estimate and covariances alike; the slot is closed. ``v`` (N_X), ``w`` (3 n): scratch."""
    n3, f_s, f_x, f_meta = _fix_rows(fix_i)
    for a in range(3):
        c = 3 * slot + a
        s = fix_i[f_s + c, c] + r[a]
        innov = z[a] - fix_i[f_x, c]
        for b in range(N_X):
            v[b] = fix_i[F_C + b, c]
        for c2 in range(n3):
            w[c2] = fix_i[f_s + c, c2]
        for b in range(N_X):
            x[b] += v[b] * innov / s
        if a < 2:
            for b in range(N_H):
                for b2 in range(N_H):
                    P[b, b2] -= v[b] * v[b2] / s
        else:
            Pv[0] -= v[X_PZ] * v[X_PZ] / s
            Pv[1] -= v[X_PZ] * v[X_VZ] / s
            Pv[2] -= v[X_VZ] * v[X_VZ] / s
        _clones_share(fix_i, w, v, 0, N_X, innov, s)
    _clone_close(fix_i, slot)


@nb.njit(**_JIT)
def _clone_close(fix_i, slot):
    """Close the slot: its columns and rows are zeroed (a slot not in flight stays zero under every update)."""
    n3, f_s, f_x, f_meta = _fix_rows(fix_i)
    for c in range(3 * slot, 3 * slot + 3):
        for b in range(N_X):
            fix_i[F_C + b, c] = 0.0
        for c2 in range(n3):
            fix_i[f_s + c, c2] = 0.0
            fix_i[f_s + c2, c] = 0.0
        fix_i[f_x, c] = 0.0
    fix_i[f_meta + FM_STEP, slot] = -1.0


@nb.njit(inline="always", **_JIT)
def _load_estimate(est, i, x, P):
    """The working state ``x`` and horizontal covariance ``P`` from environment ``i``'s estimate row."""
    x[X_PX], x[X_PY], x[X_PZ] = est[i, E_POS], est[i, E_POS + 1], est[i, E_POS + 2]
    x[X_VX], x[X_VY], x[X_VZ] = est[i, E_VEL], est[i, E_VEL + 1], est[i, E_VEL + 2]
    x[X_HEADING] = est[i, E_HEADING]
    for a in range(N_H):
        for b in range(N_H):
            P[a, b] = est[i, E_PH + N_H * a + b]


@nb.njit(inline="always", **_JIT)
def _save_estimate(est, i, x, P):
    est[i, E_POS], est[i, E_POS + 1], est[i, E_POS + 2] = x[X_PX], x[X_PY], x[X_PZ]
    est[i, E_VEL], est[i, E_VEL + 1], est[i, E_VEL + 2] = x[X_VX], x[X_VY], x[X_VZ]
    est[i, E_HEADING] = x[X_HEADING]
    for a in range(N_H):
        for b in range(N_H):
            est[i, E_PH + N_H * a + b] = P[a, b]


@nb.njit(inline="always", **_JIT)
def _euler_rates(cf, sf, ct, st, wx, wy, wz):
    """``T(Theta) omega``: the Euler-angle rates of the body rates ``omega`` (cos/sin of roll and pitch)."""
    return wx + (sf * wy + cf * wz) * st / ct, cf * wy - sf * wz, (sf * wy + cf * wz) / ct


@nb.njit(inline="always", **_JIT)
def _cos_sin_shifted(c, s, d):
    """cos and sin of ``angle + d`` from those of ``angle`` for a small ``|d|`` (half a control step's turn,
    ~1e-2 rad: the series' error ``d^4 / 24`` is far below the filter's noise)."""
    d2 = d * d
    cd, sd = 1.0 - 0.5 * d2, d * (1.0 - d2 / 6.0)
    return c * cd - s * sd, s * cd + c * sd


@nb.njit(**_JIT)
def _attitude_range(lo, hi, active, new, est, est_P, held, sens_cfg, h, heading_bias):
    """Angle / Euler-rate gyro bias filters per Euler angle, for environments ``lo .. hi - 1`` (one call for all: an
    array argument costs two atomic reference counts per call): predict with ``T(Theta_mid) omega_bar - beta``,
    update with the AHRS (the heading follows the AHRS's, bias included); then the estimate's cosines and sines
    by :func:`rov_gym._kernels._cos_sin_moved` (no sin/cos for a small change).

    ``omega_bar``: the mean of this step's and the last step's gyro samples (trapezoid); ``Theta_mid``: the
    attitude half a step ahead (``T`` changes fast in a turn: ``r tan(theta)`` couples the yaw rate into the roll
    rate). ``beta_j``: the bias of the rate of angle ``j`` (``T(Theta) b``, ``b`` the gyro's body-axis bias).
    """
    for i in range(lo, hi):
        if not active[i]:
            continue
        att0, att1, att2 = est[i, E_ATT], est[i, E_ATT + 1], est[i, E_ATT + 2]
        wx = 0.5 * (held[i, S_GYRO, 0] + est[i, E_GYRO])
        wy = 0.5 * (held[i, S_GYRO, 1] + est[i, E_GYRO + 1])
        wz = 0.5 * (held[i, S_GYRO, 2] + est[i, E_GYRO + 2])
        for a in range(3):
            est[i, E_GYRO + a] = held[i, S_GYRO, a]
        cf, sf, ct, st = est[i, E_TRIG], est[i, E_TRIG + 1], est[i, E_TRIG + 2], est[i, E_TRIG + 3]
        r0, r1, _ = _euler_rates(cf, sf, ct, st, wx, wy, wz)
        cf, sf = _cos_sin_shifted(cf, sf, 0.5 * h * (r0 - est[i, E_BIAS]))
        ct, st = _cos_sin_shifted(ct, st, 0.5 * h * (r1 - est[i, E_BIAS + 1]))
        rates = _euler_rates(cf, sf, ct, st, wx, wy, wz)
        for a in range(3):
            est[i, E_ATT + a] += h * (rates[a] - est[i, E_BIAS + a])
            q_angle = (sens_cfg[S_GYRO, SC_NOISE + a] * h) ** 2
            q_bias = (sens_cfg[S_GYRO, SC_BIAS_INNOV + a] * sens_cfg[S_GYRO, SC_BIAS_INNOV + a]
                      / sens_cfg[S_GYRO, SC_PERIOD])  # per control step
            p00, p01, p11 = est_P[i, P_ATT + a, 0], est_P[i, P_ATT + a, 1], est_P[i, P_ATT + a, 2]
            est_P[i, P_ATT + a, 0] = p00 - 2.0 * h * p01 + h * h * p11 + q_angle
            est_P[i, P_ATT + a, 1] = p01 - h * p11
            est_P[i, P_ATT + a, 2] = p11 + q_bias
        if new[i - lo, S_AHRS]:
            for a in range(3):
                # roll and pitch: the AHRS's own bias is unobservable here (no second attitude reference), its variance
                # is added to the noise's and kept under the angle's; the heading bias is the horizontal filter's d
                b2 = sens_cfg[S_AHRS, SC_BIAS0 + a] ** 2 if a < 2 or not heading_bias else 0.0
                r = sens_cfg[S_AHRS, SC_NOISE + a] ** 2 + b2
                p00, p01, p11 = est_P[i, P_ATT + a, 0], est_P[i, P_ATT + a, 1], est_P[i, P_ATT + a, 2]
                s = p00 + r
                k0, k1 = p00 / s, p01 / s
                innov = ssa_scalar(held[i, S_AHRS, a] - est[i, E_ATT + a])
                est[i, E_ATT + a] += k0 * innov
                est[i, E_BIAS + a] += k1 * innov
                est_P[i, P_ATT + a, 0] = max(p00 - k0 * p00, b2)
                est_P[i, P_ATT + a, 1] = p01 - k0 * p01
                est_P[i, P_ATT + a, 2] = p11 - k1 * p01
        for a, before in enumerate((att0, att1, att2)):
            angle = est[i, E_ATT + a]
            est[i, E_TRIG + 2 * a], est[i, E_TRIG + 2 * a + 1] = _cos_sin_moved(
                est[i, E_TRIG + 2 * a], est[i, E_TRIG + 2 * a + 1], angle, angle - before)


@nb.njit(inline="always", **_JIT)
def _rotate(trig, v0, v1, v2, transpose):
    """``R v`` (or ``R^T v``) with ``R = Rz Ry Rx`` of ``trig`` (the vehicle kernel's rotation)."""
    rot = _rotation(trig)
    if transpose:
        return _to_body(rot, v0, v1, v2)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot
    return (r00 * v0 + r01 * v1 + r02 * v2, r10 * v0 + r11 * v1 + r12 * v2, r20 * v0 + r21 * v1 + r22 * v2)


@nb.njit(inline="always", **_JIT)
def _body_bias(trig, b0, b1, b2):
    """``T(Theta)^-1 beta``: the gyro bias (body axes) of the Euler-rate bias ``beta``."""
    cf, sf, ct, st = trig[0], trig[1], trig[2], trig[3]
    return (b0 - st * b2, cf * b1 + sf * ct * b2, -sf * b1 + cf * ct * b2)


@nb.njit(inline="always", **_JIT)
def _observe_row(i, r, mode, held, est, trig, obs):
    """``obs[r, :12]`` of environment ``i``: the held sensor samples (``raw``) or the estimate (``estimator``)."""
    if mode == MODE_RAW:
        obs[r, OBS_ETA], obs[r, OBS_ETA + 1] = held[i, S_USBL, 0], held[i, S_USBL, 1]
        obs[r, OBS_ETA + 2] = held[i, S_DEPTH, 0]
        for j in range(3):
            obs[r, OBS_ETA + 3 + j] = held[i, S_AHRS, j]
            obs[r, OBS_NU + j] = held[i, S_DVL, j]
            obs[r, OBS_NU + 3 + j] = held[i, S_GYRO, j]
    elif mode == MODE_ESTIMATOR:
        # heading psi - d; body velocity R(phi, theta, psi - d)^T v = R(phi, theta, psi)^T R_z(d) v (trig: of psi)
        d = est[i, E_HEADING]
        c, s = np.cos(d), np.sin(d)
        vx, vy = est[i, E_VEL], est[i, E_VEL + 1]
        vb = _rotate(trig, c * vx - s * vy, s * vx + c * vy, est[i, E_VEL + 2], True)
        for j in range(3):
            obs[r, OBS_ETA + j] = est[i, E_POS + j]
            obs[r, OBS_ETA + 3 + j] = est[i, E_ATT + j]
            obs[r, OBS_NU + j] = vb[j]
        bb = _body_bias(trig, est[i, E_BIAS], est[i, E_BIAS + 1], est[i, E_BIAS + 2])
        for j in range(3):
            obs[r, OBS_NU + 3 + j] = held[i, S_GYRO, j] - bb[j]
        obs[r, OBS_ETA + 5] -= d


@nb.njit(inline="always", **_JIT)
def _write_variance(est, est_P, i, out, r, c):
    """Environment ``i``'s covariance diagonal into ``out[r, c:c + 12]``: position, NED velocity, attitude
    (heading: plus ``var d``), gyro bias."""
    for a in range(2):
        out[r, c + a] = est[i, E_PH + (N_H + 1) * a]
        out[r, c + 3 + a] = est[i, E_PH + (N_H + 1) * (2 + a)]
    out[r, c + 2], out[r, c + 5] = est_P[i, P_VERTICAL, 0], est_P[i, P_VERTICAL, 2]
    for a in range(3):
        out[r, c + 6 + a] = est_P[i, P_ATT + a, 0]
        out[r, c + 9 + a] = est_P[i, P_ATT + a, 2]
    out[r, c + 8] += est[i, E_PH + (N_H + 1) * 4]


@nb.njit(inline="always", **_JIT)
def _flag_rows(lo, hi, block, cols, out):
    for i in range(lo, hi):
        for c in range(cols.shape[0]):
            out[i, c] = block[i, cols[c]] > 0.5


@nb.njit(**_JIT)
def flag_columns_serial(block, cols, out):
    """``out[i, c] = block[i, cols[c]] > 0.5``: the info block's flag columns as bools, in one pass over its rows
    (NumPy's comparison of each strided column block costs twice as much at 4096 environments)."""
    _flag_rows(0, block.shape[0], block, cols, out)


@nb.njit(parallel=True, **_JIT)
def flag_columns_parallel(block, cols, out):
    """:func:`flag_columns_serial` over the step's thread chunks, so that each thread reads the rows it wrote."""
    n = block.shape[0]
    n_chunks = min(n, THREAD_CHUNKS)
    for c in nb.prange(n_chunks):
        lo, hi = chunk_bounds(c, n, n_chunks)
        _flag_rows(lo, hi, block, cols, out)


@nb.njit(**_JIT)
def navigation_variance(idx, est, est_P, out):
    """:func:`_write_variance` of environments ``idx`` into ``out[r]`` (the ``info`` at reset)."""
    for r in range(idx.shape[0]):
        _write_variance(est, est_P, idx[r], out, r, 0)


@nb.njit(inline="always", **_JIT)
def _write_nav_info(i, mode, held, valid, est, est_P, faults, icol, info):
    if icol[IC_RAW_ETA] >= 0:
        c = icol[IC_RAW_ETA]
        info[i, c], info[i, c + 1], info[i, c + 2] = held[i, S_USBL, 0], held[i, S_USBL, 1], held[i, S_DEPTH, 0]
        for j in range(3):
            info[i, c + 3 + j] = held[i, S_AHRS, j]
            info[i, icol[IC_RAW_NU] + j] = held[i, S_DVL, j]
            info[i, icol[IC_RAW_NU] + 3 + j] = held[i, S_GYRO, j]
        for s in range(N_SENSORS):
            info[i, icol[IC_VALID] + s] = valid[i, s]
        c = icol[IC_VARIANCE]
        _write_variance(est, est_P, i, info, i, c)
    if icol[IC_FAULT] >= 0:
        c = icol[IC_FAULT]
        n_act = faults.shape[2]
        active = 0.0
        for k in range(n_act):
            gain, stuck = faults[i, FAULT_GAIN, k], faults[i, FAULT_STUCK, k]
            info[i, c + 1 + k] = gain
            info[i, c + 1 + n_act + k] = stuck
            if gain != 1.0 or stuck > 0.0:
                active = 1.0
        info[i, c] = active


@nb.njit(**_JIT)
def _sample_range(lo, hi, active, step_count, truth, sens_cfg, water_depth, bias, held, valid, bad, rng, new):
    """Every sensor due at step ``k`` samples the true state of its measurement time ``k - latency``, for
    environments ``lo .. hi - 1``; ``new[i - lo, s]``: a valid sample of sensor ``s`` arrived."""
    n_ring = truth.shape[1]
    due = np.empty(((hi - lo) * N_SENSORS, 3), dtype=np.int64)  # [environment, sensor, truth-ring row]
    n_due = 0
    for i in range(lo, hi):
        if not active[i]:
            continue
        k = step_count[i]
        for s in range(N_SENSORS):
            new[i - lo, s] = False
            if sens_cfg[s, SC_ON] <= 0.0:
                continue
            m = k - int(sens_cfg[s, SC_LATENCY])
            if m >= 0 and m % int(sens_cfg[s, SC_PERIOD]) == 0:
                due[n_due, 0], due[n_due, 1], due[n_due, 2] = i, s, m % n_ring
                n_due += 1
    _sample(due, n_due, truth, sens_cfg, water_depth, bias, held, valid, bad, rng, False)
    for q in range(n_due):
        new[due[q, 0] - lo, due[q, 1]] = valid[due[q, 0], due[q, 1]] > 0.0


@nb.njit(inline="always", **_JIT)
def _delayed_measurements(i, k, new_r, held, sens_cfg, hist_i, x, trig, trig_past, m_row):
    """The step's DVL (rotated to NED) and depth measurements into ``m_row`` (layout ``M_*``), each shifted to
    step ``k``; ``new_r``: the sensors' row of ``new``; ``trig_past``: scratch (6).

    A sample measured ``L`` steps ago is compared with the estimate of its own time: ``z + (x_k - x_{k-L})``, the
    change of the estimate since (accelerometer-driven) added; the DVL sample is rotated with the attitude
    estimate of its measurement time."""
    n_hist = hist_i.shape[0]
    lat = int(sens_cfg[S_DVL, SC_LATENCY])
    m_row[M_DVL_OK] = 1.0 if new_r[S_DVL] else 0.0
    if new_r[S_DVL]:
        past = (k - lat) % n_hist
        if lat == 0:
            vn = _rotate(trig, held[i, S_DVL, 0], held[i, S_DVL, 1], held[i, S_DVL, 2], False)
        else:
            for j in range(6):
                trig_past[j] = hist_i[past, H_TRIG + j]
            vn = _rotate(trig_past, held[i, S_DVL, 0], held[i, S_DVL, 1], held[i, S_DVL, 2], False)
        for j, xj in enumerate((X_VX, X_VY, X_VZ)):
            m_row[M_DVL + j] = vn[j] + (0.0 if lat == 0 else x[xj] - hist_i[past, H_X + xj])
    lat = int(sens_cfg[S_DEPTH, SC_LATENCY])
    m_row[M_DEPTH_OK] = 1.0 if new_r[S_DEPTH] else 0.0
    if new_r[S_DEPTH]:
        past = (k - lat) % n_hist
        m_row[M_DEPTH] = held[i, S_DEPTH, 0] + (0.0 if lat == 0 else x[X_PZ] - hist_i[past, H_X + X_PZ])


@nb.njit(**_JIT)
def _usbl_fix(i, k, held, sens_cfg, nav_cfg, est, fix_i, x, P, Pv, z, r_usbl, v, w):
    """The USBL fix delivered at step ``k`` (measured ``L`` steps ago), chi-square gated against the filtered
    position of its measurement time, updates the state through its clone (:func:`_clone_fix`); True if applied."""
    u = sens_cfg[S_USBL]
    period = int(u[SC_PERIOD])
    slot = ((k - int(u[SC_LATENCY])) // period) % (fix_i.shape[1] // 3)
    f_meta = _fix_rows(fix_i)[3]
    slant = 0.0
    for a in range(3):
        z[a] = held[i, S_USBL, a]
        slant += z[a] * z[a]
    rr = u[SC_RANGE_NOISE] * np.sqrt(slant)
    d2 = 0.0
    for a in range(3):
        r_usbl[a] = u[SC_NOISE + a] ** 2 + rr * rr
        e = z[a] - fix_i[f_meta + FM_GATE_X + a, slot]
        d2 += e * e / (fix_i[f_meta + FM_GATE_VAR + a, slot] + r_usbl[a])
    gate = nav_cfg[NC_GATE] if est[i, E_REJECTED] < MAX_REJECTED else np.inf
    if d2 > gate:
        est[i, E_REJECTED] += 1.0
        _clone_close(fix_i, slot)
        return False
    est[i, E_REJECTED] = 0.0
    _clone_fix(fix_i, slot, z, r_usbl, x, P, Pv, v, w)
    return True


@nb.njit(**_JIT)
def _estimator_range(lo, hi, active, step_count, new, held, sens_cfg, nav_cfg, est, est_P, hist, fix, h, r_dvl,
                     r_depth):
    """One control step of the filter (docs/ocean.md, "The estimator") for environments ``lo .. hi - 1``;
    ``new[i - lo]``: the sensors with a new sample."""
    work, P, w = np.empty((8, 8)), np.empty((N_H, N_H)), np.empty(fix.shape[2])  # scratch: one buffer, row views
    trig, trig_past = work[0, :6], work[1, :6]
    x, x_before, v = work[2, :N_X], work[3, :N_X], work[4, :N_X]
    acc, z, r_usbl, ph, m_row = work[5, :3], work[5, 3:6], work[6, :3], work[6, 3:3 + N_H], work[7, :M_SIZE]
    u_lat, u_period = int(sens_cfg[S_USBL, SC_LATENCY]), int(sens_cfg[S_USBL, SC_PERIOD])
    n_hist = hist.shape[1]
    _attitude_range(lo, hi, active, new, est, est_P, held, sens_cfg, h, nav_cfg[NC_HEADING_BIAS] > 0.0)
    for i in range(lo, hi):
        if not active[i]:
            continue
        k = step_count[i]
        hist_i, fix_i, new_r, Pv = hist[i], fix[i], new[i - lo], est_P[i, P_VERTICAL]  # Pv: updated in place
        for j in range(6):
            trig[j] = est[i, E_TRIG + j]
        _load_estimate(est, i, x, P)
        if nav_cfg[NC_ACCELEROMETER] > 0.0:
            _ned_acceleration(trig, held[i, S_ACCEL, 0], held[i, S_ACCEL, 1], held[i, S_ACCEL, 2], acc)
        else:
            acc[0], acc[1], acc[2] = 0.0, 0.0, 0.0
        f0, f1, f2, f3 = _predict(x, P, Pv, h, nav_cfg[NC_ACCEL_PSD], nav_cfg[NC_HEADING_PSD], acc)
        if _fixes_in_flight(fix_i):
            _clone_predict(fix_i, h, f0, f1, f2, f3)
        # a call, inlined or not, costs two atomic reference-count updates per array argument: only on a sample
        if new_r[S_DVL] or new_r[S_DEPTH]:
            _delayed_measurements(i, k, new_r, held, sens_cfg, hist_i, x, trig, trig_past, m_row)
            _position_measurements(x, P, Pv, m_row, r_dvl, r_depth, est_P[i, P_ATT + 2, 0], ph, fix_i, w)
        if new_r[S_USBL] and k - u_lat >= 0:
            for j in range(N_X):
                x_before[j] = x[j]
            if _usbl_fix(i, k, held, sens_cfg, nav_cfg, est, fix_i, x, P, Pv, z, r_usbl, v, w):
                # the rows of the DVL's and depth's latency window take the fix's correction too
                for slot in range(n_hist):
                    if slot != k % n_hist:
                        for j in range(N_X):
                            hist_i[slot, H_X + j] += x[j] - x_before[j]
        if sens_cfg[S_USBL, SC_ON] > 0.0 and k % u_period == 0:
            _clone_open(fix_i, (k // u_period) % (fix_i.shape[1] // 3), k, x, P, Pv)
        for j in range(N_X):
            hist_i[k % n_hist, H_X + j] = x[j]
        for j in range(6):
            hist_i[k % n_hist, H_TRIG + j] = trig[j]
        _save_estimate(est, i, x, P)


@nb.njit(inline="always", **_JIT)
def measurement_variances(sens_cfg):
    """The filter's measurement variances: the DVL's per axis, and the depth's (its noise and its bias)."""
    return sens_cfg[S_DVL, SC_NOISE] ** 2, sens_cfg[S_DEPTH, SC_NOISE] ** 2 + sens_cfg[S_DEPTH, SC_BIAS0] ** 2


@nb.njit(**_JIT)
def _navigation_range(lo, hi, active, step_count, state, nav_cfg, sens_cfg, truth, bias, held, valid, bad, est,
                      est_P, hist, fix, rng, faults, icol, obs, info):
    """The navigation stage of environments ``lo .. hi - 1``, stage by stage: the truth ring, the sensors, the
    filter, the observation and ``info`` (per-row work indexes the arrays: a view in the loop costs two atomic
    reference-count updates per environment)."""
    mode = int(nav_cfg[NC_MODE])
    h = nav_cfg[NC_DT]
    n_ring = truth.shape[1]
    trig = np.empty(6)
    new = np.zeros((hi - lo, N_SENSORS), dtype=np.bool_)
    r_dvl, r_depth = measurement_variances(sens_cfg)
    for i in range(lo, hi):
        if active[i]:
            k = step_count[i]
            _write_truth(truth, i, k % n_ring, (k - 1) % n_ring, state, h, False, trig)
    _sample_range(lo, hi, active, step_count, truth, sens_cfg, nav_cfg[NC_DEPTH], bias, held, valid, bad, rng, new)
    if mode == MODE_ESTIMATOR:
        _estimator_range(lo, hi, active, step_count, new, held, sens_cfg, nav_cfg, est, est_P, hist, fix, h, r_dvl,
                         r_depth)
    for i in range(lo, hi):
        if active[i]:
            for j in range(6):
                trig[j] = est[i, E_TRIG + j]
            _observe_row(i, i, mode, held, est, trig, obs)
            _write_nav_info(i, mode, held, valid, est, est_P, faults, icol, info)


@nb.njit(**_JIT)
def navigation_reset(idx, state, nav_cfg, sens_cfg, truth, bias, held, valid, bad, est, est_P, hist, fix, rng):
    """Reset the sensors and the filter of environments ``idx``: an initial fix of every sensor (valid, no
    outlier), the truth ring filled with the initial state, the filter started from the fixes."""
    trig = np.empty(6)
    x, P = np.empty(N_X), np.empty((N_H, N_H))
    due = np.zeros((N_SENSORS, 3), dtype=np.int64)  # [environment, sensor, truth-ring row 0]
    for i in idx:
        row = truth[i, 0]
        # no acceleration before the start: f = -g e_z in NED
        _write_truth(truth, i, 0, 0, state, nav_cfg[NC_DT], True, trig)
        for slot in range(1, truth.shape[1]):
            for j in range(TRUTH_ROW):
                truth[i, slot, j] = row[j]
        n_due = 0
        for s in range(N_SENSORS):
            bad[i, s] = 0.0
            valid[i, s] = 0.0
            for j in range(3):
                held[i, s, j] = 0.0
                bias[i, s, j] = 0.0
            if sens_cfg[s, SC_ON] > 0.0:
                due[n_due, 0], due[n_due, 1] = i, s
                n_due += 1
        _sample(due, n_due, truth, sens_cfg, nav_cfg[NC_DEPTH], bias, held, valid, bad, rng, True)
        _reset_estimate(i, state, nav_cfg, sens_cfg, held, valid, est, est_P, hist, fix, trig, x, P)


@nb.njit(**_JIT)
def _reset_estimate(i, state, nav_cfg, sens_cfg, held, valid, est, est_P, hist, fix, trig, x, P):
    """The filter of environment ``i`` started from the sensors' initial fixes (``d = 0`` with the AHRS heading
    bias's variance)."""
    u = sens_cfg[S_USBL]
    rr = u[SC_RANGE_NOISE] * np.sqrt(state[i, 0] ** 2 + state[i, 1] ** 2 + state[i, 2] ** 2)
    est[i, E_REJECTED] = 0.0
    for a in range(3):
        est[i, E_ATT + a] = held[i, S_AHRS, a]
        est[i, E_BIAS + a] = 0.0
        est[i, E_GYRO + a] = held[i, S_GYRO, a]
        g = sens_cfg[S_GYRO, SC_BIAS0 + a]
        b2 = sens_cfg[S_AHRS, SC_BIAS0 + a] ** 2 if a < 2 or nav_cfg[NC_HEADING_BIAS] <= 0.0 else 0.0
        est_P[i, P_ATT + a, 0] = sens_cfg[S_AHRS, SC_NOISE + a] ** 2 + b2
        est_P[i, P_ATT + a, 1] = 0.0
        est_P[i, P_ATT + a, 2] = max(g * g, 1e-12)
    attitude_trig(est[i, E_ATT - 3:E_ATT + 3], trig)
    for j in range(6):
        est[i, E_TRIG + j] = trig[j]
    dvl_ok = valid[i, S_DVL] > 0.0
    vn = _rotate(trig, held[i, S_DVL, 0], held[i, S_DVL, 1], held[i, S_DVL, 2], False)
    var_v = sens_cfg[S_DVL, SC_NOISE] ** 2 + 1e-6 if dvl_ok else 0.01
    x[X_PX], x[X_PY], x[X_PZ] = held[i, S_USBL, 0], held[i, S_USBL, 1], held[i, S_DEPTH, 0]
    x[X_VX], x[X_VY], x[X_VZ] = (vn[0], vn[1], vn[2]) if dvl_ok else (0.0, 0.0, 0.0)
    x[X_HEADING] = 0.0
    for a in range(N_H):
        for b in range(N_H):
            P[a, b] = 0.0
    for a in range(2):
        P[a, a] = u[SC_NOISE + a] ** 2 + rr * rr
        P[2 + a, 2 + a] = var_v
    P[4, 4] = sens_cfg[S_AHRS, SC_BIAS0 + 2] ** 2 if nav_cfg[NC_HEADING_BIAS] > 0.0 else 0.0
    Pv = est_P[i, P_VERTICAL]
    Pv[0], Pv[1], Pv[2] = sens_cfg[S_DEPTH, SC_NOISE] ** 2 + 1e-6, 0.0, var_v
    _save_estimate(est, i, x, P)
    for slot in range(hist.shape[1]):
        for j in range(N_X):
            hist[i, slot, H_X + j] = x[j]
        for j in range(6):
            hist[i, slot, H_TRIG + j] = trig[j]
    fix[i] = 0.0
    f_meta = _fix_rows(fix[i])[3]
    for slot in range(fix.shape[2] // 3):
        fix[i, f_meta + FM_STEP, slot] = -1.0
    if u[SC_ON] > 0.0:  # the fix measured at step 0, delivered L steps on
        _clone_open(fix[i], 0, 0, x, P, Pv)


@nb.njit(**_JIT)
def navigation_observe(idx, mode, held, est, obs_rows):
    """``obs_rows[r, :12]`` for environments ``idx[r]`` (the observation at reset)."""
    trig = np.empty(6)
    for r in range(idx.shape[0]):
        i = idx[r]
        attitude_trig(est[i, E_ATT - 3:E_ATT + 3], trig)
        _observe_row(i, r, mode, held, est, trig, obs_rows)


# ------------------------------------------------------------------ the whole step
@nb.njit(**_JIT)
def _start_faults(lo, hi, active, step_count, fault_onset, fault_mask, fault_loss, stuck, u, faults):
    """The faults due at this step (``step_count == fault_onset``): a stuck thruster holds its command ``u``, a
    lossy one gets the gain ``1 - loss``."""
    for i in range(lo, hi):
        if not active[i] or step_count[i] != fault_onset[i]:
            continue
        for k in range(u.shape[1]):
            m = fault_mask[i, k]
            if stuck:
                faults[i, FAULT_STUCK_VALUE, k] = u[i, k] if m else 0.0
                faults[i, FAULT_STUCK, k] = 1.0 if m else 0.0
            else:
                faults[i, FAULT_GAIN, k] = 1.0 - fault_loss[i, k] if m else 1.0


@nb.njit(**_JIT)
def _ocean_range(lo, hi, active, action, cfg, mats, u_lim, act, state, u, faults, params, fluid, step_count, ref_rows,
                 noise_block, taus, flags, reward, obs, info, base, cur_cfg, cur_env, cur_x, wave_cfg, waves,
                 wave_state, rng, icol, nav_on, nav_cfg, sens_cfg, truth, bias, held, valid, bad, est, est_P, hist, fix,
                 fault_onset, fault_mask, fault_loss, stuck):
    dt = cfg[C_DT]
    for c0 in range(lo, hi, OCEAN_CHUNK):  # each stage over a chunk whose rows stay in cache
        c1 = min(c0 + OCEAN_CHUNK, hi)
        _start_faults(c0, c1, active, step_count, fault_onset, fault_mask, fault_loss, stuck, u, faults)
        _fluid_range(c0, c1, active, step_count, state, dt, cur_cfg, cur_env, cur_x, wave_cfg, waves, wave_state, rng,
                     base, fluid, icol, info)
        _control_range(c0, c1, active, action, cfg, mats, u_lim, act, state, u, faults, params, fluid, step_count,
                       ref_rows, noise_block, taus, flags, reward, obs, info)
        if nav_on:
            _navigation_range(c0, c1, active, step_count, state, nav_cfg, sens_cfg, truth, bias, held, valid, bad,
                              est, est_P, hist, fix, rng, faults, icol, obs, info)


@nb.njit(inline="always", **_JIT)
def _part1(store, layout, k):
    o = layout[k, 0]
    return store[o:o + layout[k, 1]]


@nb.njit(inline="always", **_JIT)
def _part2(store, layout, k):
    o, d0, d1 = layout[k, 0], layout[k, 1], layout[k, 2]
    return store[o:o + d0 * d1].reshape((d0, d1))


@nb.njit(inline="always", **_JIT)
def _part3(store, layout, k):
    o, d0, d1, d2 = layout[k, 0], layout[k, 1], layout[k, 2], layout[k, 3]
    return store[o:o + d0 * d1 * d2].reshape((d0, d1, d2))


@nb.njit(inline="always", **_JIT)
def _unpack(store, layout):
    """The arrays of :data:`PACKED_ARRAYS`, views of ``store``."""
    return (_part1(store, layout, 0), _part2(store, layout, 1), _part2(store, layout, 2), _part1(store, layout, 3),
            _part3(store, layout, 4), _part2(store, layout, 5), _part1(store, layout, 6), _part2(store, layout, 7),
            _part3(store, layout, 8), _part3(store, layout, 9), _part3(store, layout, 10), _part2(store, layout, 11),
            _part2(store, layout, 12), _part2(store, layout, 13), _part3(store, layout, 14),
            _part3(store, layout, 15), _part3(store, layout, 16), _part2(store, layout, 17))


@nb.njit(**_JIT)
def ocean_step_serial(active, action, cfg, mats, u_lim, act, state, u, faults, params, fluid, step_count, ref_rows,
                      noise_block, taus, flags, reward, obs, info, base, store, layout, rng, icol, nav_on, fault_onset,
                      fault_mask, stuck):
    """One control period of a scenario with ocean conditions, in one call.

    Per environment: the faults due, the fluid rows of the period (:func:`fluid_step_serial`), the vehicle's step
    (:func:`rov_gym._kernels.control_step_serial`, its arguments first) and, with ``nav_on``, the sensors, filter,
    observation and ``info`` columns (the true state of step ``k`` enters the ring ``truth``; sensor ``s``
    delivers at step ``k`` the sample measured at ``k - latency`` if that is one of its sampling steps; a USBL fix
    updates the filter through the clone of the position its measurement step opened in ``fix``). ``store``,
    ``layout``: the models' arrays (:data:`PACKED_ARRAYS`). Returns ``False``, changing nothing, if an active
    environment's action is not finite.
    """
    if not _actions_finite(active, action):
        return False
    (cur_cfg, cur_env, cur_x, wave_cfg, waves, wave_state, nav_cfg, sens_cfg, truth, bias, held, valid, bad, est,
     est_P, hist, fix, fault_loss) = _unpack(store, layout)
    _ocean_range(0, state.shape[0], active, action, cfg, mats, u_lim, act, state, u, faults, params, fluid, step_count,
                 ref_rows, noise_block, taus, flags, reward, obs, info, base, cur_cfg, cur_env, cur_x, wave_cfg, waves,
                 wave_state, rng, icol, nav_on, nav_cfg, sens_cfg, truth, bias, held, valid, bad, est, est_P, hist, fix,
                 fault_onset, fault_mask, fault_loss, stuck)
    return True


@nb.njit(parallel=True, **_JIT)
def ocean_step_parallel(active, action, cfg, mats, u_lim, act, state, u, faults, params, fluid, step_count, ref_rows,
                        noise_block, taus, flags, reward, obs, info, base, store, layout, rng, icol, nav_on,
                        fault_onset, fault_mask, stuck):
    """As :func:`ocean_step_serial`, environments split in chunks across threads."""
    if not _actions_finite(active, action):
        return False
    (cur_cfg, cur_env, cur_x, wave_cfg, waves, wave_state, nav_cfg, sens_cfg, truth, bias, held, valid, bad, est,
     est_P, hist, fix, fault_loss) = _unpack(store, layout)
    n = state.shape[0]
    n_chunks = min(n, THREAD_CHUNKS)
    for c in nb.prange(n_chunks):
        lo, hi = chunk_bounds(c, n, n_chunks)
        _ocean_range(lo, hi, active, action, cfg, mats, u_lim, act, state, u, faults, params, fluid, step_count,
                     ref_rows, noise_block, taus, flags, reward, obs, info, base, cur_cfg, cur_env, cur_x, wave_cfg,
                     waves, wave_state, rng, icol, nav_on, nav_cfg, sens_cfg, truth, bias, held, valid, bad, est,
                     est_P, hist, fix, fault_onset, fault_mask, fault_loss, stuck)
    return True
