"""The per-simulator state of the ocean and navigation models: draws at reset, the one compiled call per step.

:class:`OceanRuntime` is owned by :class:`rov_gym.simulator.BatchSimulator` when the scenario has
``conditions`` (:class:`rov_gym.ocean.OceanConditions`). Every per-episode draw comes from the environment's
own NumPy generator at reset (current means and initial state, wave components, the fault, the seed of the
compiled per-environment stream), after the simulator's own draws.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from rov_gym import _kernels
from rov_gym import _ocean_kernels as ok
from rov_gym.kernel_dispatch import SerialOrThreaded
from rov_gym.ocean import (
    CURRENT_PROFILES,
    DROPOUT_KINDS,
    OBSERVATION_MODES,
    OceanConditions,
    SensorSpec,
    draw_wave_components,
    gauss_markov_coefficients,
)

#: ``info`` keys holding 0/1 flags in the info array, handed out as booleans.
BOOL_INFO_KEYS = ("sensor_valid", "fault_active", "thruster_stuck")


def _steps(seconds: float, dt: float) -> int:
    return int(round(seconds / dt))


def _sensor_row(spec: SensorSpec, dt: float) -> np.ndarray:
    """One row of ``sens_cfg`` (layout ``SC_*``) for a control period ``dt``."""
    row = np.zeros(ok.SC_SIZE)
    period = max(1, _steps(1.0 / spec.rate, dt))
    ts = period * dt
    row[ok.SC_ON], row[ok.SC_PERIOD], row[ok.SC_LATENCY] = 1.0, period, _steps(spec.latency, dt)
    row[ok.SC_NOISE:ok.SC_NOISE + 3] = spec.noise
    if spec.bias == "random_walk":
        row[ok.SC_BIAS_DECAY] = 1.0
        row[ok.SC_BIAS_INNOV:ok.SC_BIAS_INNOV + 3] = np.asarray(spec.bias_walk) * math.sqrt(ts)
    elif spec.bias == "gauss_markov":
        a = math.exp(-ts / spec.bias_tau)
        row[ok.SC_BIAS_DECAY] = a
        row[ok.SC_BIAS_INNOV:ok.SC_BIAS_INNOV + 3] = np.asarray(spec.bias_std) * math.sqrt(1.0 - a * a)
    if spec.bias != "none":
        row[ok.SC_BIAS0:ok.SC_BIAS0 + 3] = spec.bias_std
    row[ok.SC_DROPOUT] = DROPOUT_KINDS.index(spec.dropout)
    q = spec.dropout_probability
    if spec.dropout == "iid":
        row[ok.SC_P_ENTER] = q
    elif spec.dropout == "burst":
        leave = 1.0 / spec.burst_length
        row[ok.SC_P_LEAVE], row[ok.SC_P_ENTER] = leave, min(1.0, q * leave / (1.0 - q))
    row[ok.SC_MAX_ALT] = spec.max_altitude
    row[ok.SC_RANGE_NOISE], row[ok.SC_OUTLIER_P], row[ok.SC_OUTLIER_STD] = (
        spec.range_noise, spec.outlier_probability, spec.outlier_std)
    return row


def _bias_psd(spec: SensorSpec, axis: int) -> float:
    """Spectral density (units^2/s) of the noise driving sensor bias ``axis``: ``2 sigma^2 / tau`` (Gauss-Markov,
    its short-time random walk), ``walk^2`` (random walk), 0 (none)."""
    if spec.bias == "gauss_markov":
        return 2.0 * float(np.broadcast_to(spec.bias_std, 3)[axis]) ** 2 / spec.bias_tau
    if spec.bias == "random_walk":
        return float(np.broadcast_to(spec.bias_walk, 3)[axis]) ** 2
    return 0.0


class OceanRuntime:
    """Arrays and per-step calls of a scenario's :class:`OceanConditions` for ``n`` environments.

    Args:
        conditions: The models.
        n: Environments.
        dt: Control period (s).
        n_act: Actuators (thrusters) of the scenario's actuator model.
        info_start: First free column of the simulator's info rows.
    """

    def __init__(self, conditions: OceanConditions, n: int, dt: float, n_act: int, info_start: int) -> None:
        c = conditions
        self.conditions, self.n, self.dt, self.n_act = c, n, dt, n_act
        if c.fault is not None and c.fault.n_thrusters > n_act:
            raise ValueError(f"conditions.fault.n_thrusters must be in [1, {n_act}] (the actuator has {n_act} "
                             f"thrusters), got {c.fault.n_thrusters}")
        self.rng = np.zeros(n, dtype=np.uint64)
        # current
        self.cur_cfg = np.zeros(ok.CC_SIZE)
        self.cur_cfg[ok.CC_UPDATE_STEPS] = 1
        self.cur_env = np.zeros((n, ok.CE_SIZE))
        self.cur_x = np.zeros((n, 3))
        if c.current is not None:
            m = c.current
            self.cur_cfg[ok.CC_ON] = 1.0
            steps = max(1, _steps(m.update_period, dt))
            self.cur_cfg[ok.CC_UPDATE_STEPS] = steps
            for j, (tau, std) in enumerate(((m.speed_tau, m.speed_std), (m.vertical_tau, m.vertical_std),
                                            (m.heading_tau, m.heading_std))):
                self.cur_cfg[ok.CC_A + j], self.cur_cfg[ok.CC_B + j] = gauss_markov_coefficients(tau, std,
                                                                                                 steps * dt)
            self.cur_cfg[ok.CC_PROFILE] = CURRENT_PROFILES.index(m.profile)
            self.cur_cfg[ok.CC_DEPTH], self.cur_cfg[ok.CC_EXPONENT] = c.water_depth, m.exponent
        # waves
        self.wave_cfg = np.zeros(ok.WV_SIZE)
        self.wave_cfg[ok.WV_UPDATE_STEPS] = 1
        n_comp = c.waves.n_components if c.waves is not None else 1
        self.waves = np.zeros((n, n_comp, ok.WC_SIZE))
        self.wave_state = np.zeros((n, ok.WS_SIZE))
        if c.waves is not None:
            self.wave_cfg[ok.WV_ON] = 1.0
            self.wave_cfg[ok.WV_UPDATE_STEPS] = max(1, _steps(c.waves.update_period, dt))
        # thruster fault: per environment the onset step (-1: none), the faulty thrusters and their loss
        self.fault_onset = np.full(n, -1, dtype=np.int64)
        self.fault_mask = np.zeros((n, n_act), dtype=bool)
        self.fault_loss = np.zeros((n, n_act))
        self._stuck = c.fault is not None and c.fault.kind == "stuck"
        # navigation
        nav = c.navigation
        self.nav_cfg = np.zeros(ok.NC_SIZE)
        self.sens_cfg = np.zeros((ok.N_SENSORS, ok.SC_SIZE))
        self.sens_cfg[:, ok.SC_PERIOD] = 1
        if nav is not None:
            self.nav_cfg[ok.NC_MODE] = OBSERVATION_MODES.index(nav.mode)
            self.nav_cfg[ok.NC_ACCEL_PSD], self.nav_cfg[ok.NC_GATE] = nav.estimator.accel_psd, nav.estimator.gate
            self.nav_cfg[ok.NC_ACCELEROMETER] = float(nav.estimator.accelerometer)
            self.nav_cfg[ok.NC_HEADING_BIAS] = float(nav.estimator.heading_bias)
            self.nav_cfg[ok.NC_HEADING_PSD] = _bias_psd(nav.ahrs, 2) if nav.estimator.heading_bias else 0.0
            for s, spec in enumerate(nav.sensors()):
                self.sens_cfg[s] = _sensor_row(spec, dt)
        self.nav_cfg[ok.NC_DEPTH], self.nav_cfg[ok.NC_DT] = c.water_depth, dt
        self.mode = int(self.nav_cfg[ok.NC_MODE])
        # at least two rows: each step's specific force differences its NED velocity with the step before's
        ring = max(int(self.sens_cfg[:, ok.SC_LATENCY].max()) + 1, 2)
        hist = int(self.sens_cfg[[ok.S_DVL, ok.S_DEPTH], ok.SC_LATENCY].max()) + 1
        # USBL fixes in flight at once: one per sampling period within the latency
        slots = int(self.sens_cfg[ok.S_USBL, ok.SC_LATENCY]) // int(self.sens_cfg[ok.S_USBL, ok.SC_PERIOD]) + 1
        m = n
        self.truth = np.zeros((m, ring, ok.TRUTH_ROW))
        self.bias = np.zeros((m, ok.N_SENSORS, 3))
        self.held = np.zeros((m, ok.N_SENSORS, 3))
        self.valid = np.zeros((m, ok.N_SENSORS))
        self.bad = np.zeros((m, ok.N_SENSORS))
        self.est = np.zeros((m, ok.EST_SIZE))
        self.est_P = np.zeros((m, ok.P_ROWS, 3))
        self.hist = np.zeros((m, hist, ok.HIST_SIZE))
        self.fix = np.zeros((m, ok.N_X + 3 * slots + 1 + ok.FM_SIZE, 3 * slots))
        # info columns
        self.icol = np.full(ok.IC_SIZE, -1, dtype=np.int64)
        self.info_slices: dict[str, slice | int] = {}
        col = info_start

        def add(key: str, ic: int, width: int, scalar: bool = False) -> None:
            nonlocal col
            if ic >= 0:
                self.icol[ic] = col
            self.info_slices[key] = col if scalar else slice(col, col + width)
            col += width

        add("current", ok.IC_CURRENT, 3)
        add("wave_velocity", ok.IC_WAVE, 3)
        if nav is not None:
            add("raw_eta", ok.IC_RAW_ETA, 6)
            add("raw_nu", ok.IC_RAW_NU, 6)
            add("sensor_valid", ok.IC_VALID, ok.N_SENSORS)
            add("estimate_variance", ok.IC_VARIANCE, 12)
        if c.fault is not None:
            add("fault_active", ok.IC_FAULT, 1, scalar=True)
            add("thruster_gain", -1, n_act)
            add("thruster_stuck", -1, n_act)
        self.info_end = col
        self.has_navigation_call = nav is not None or c.fault is not None
        self._step_kernel = SerialOrThreaded(ok.ocean_step_serial, ok.ocean_step_parallel)
        self._store, self._layout = self._pack()
        # the kernel's arguments after the scenario's current, in its order: built once (the arrays are never
        # rebound, only written), since at one environment the step's Python costs as much as its physics
        self._step_args = (self._store, self._layout, self.rng, self.icol, self.has_navigation_call, self.fault_onset,
                           self.fault_mask, self._stuck)

    def _pack(self) -> tuple[np.ndarray, np.ndarray]:
        """Move the float arrays of :data:`rov_gym._ocean_kernels.PACKED_ARRAYS` into one buffer; the attributes
        become views of it. Returns the buffer and its layout (rows ``[offset, d0, d1, d2]``)."""
        arrays = [getattr(self, name) for name, _ in ok.PACKED_ARRAYS]
        store = np.empty(sum(a.size for a in arrays))
        layout = np.zeros((len(arrays), 4), dtype=np.int64)
        offset = 0
        for row, ((name, ndim), a) in enumerate(zip(ok.PACKED_ARRAYS, arrays, strict=True)):
            assert a.ndim == ndim and a.dtype == np.float64, name
            view = store[offset:offset + a.size].reshape(a.shape)
            view[...] = a
            layout[row, 0], layout[row, 1:1 + ndim] = offset, a.shape
            setattr(self, name, view)
            offset += a.size
        return store, layout

    @property
    def replaces_observation(self) -> bool:
        return self.conditions.replaces_observation

    # ------------------------------------------------------------------ reset
    def reset(self, idx: np.ndarray, rngs: Sequence[np.random.Generator], state: np.ndarray,
              faults: np.ndarray, info: np.ndarray) -> None:
        """Draw the episodes of environments ``idx`` and reset their sensors, filter and faults."""
        c = self.conditions
        idx = np.asarray(idx, dtype=np.int64)
        for i in idx:
            rng = rngs[i]
            self.rng[i] = np.uint64(rng.integers(0, 2**63))
            if c.current is not None:
                self._reset_current(i, rng)
            if c.waves is not None:
                comps = draw_wave_components(c.waves, rng)
                a, w, k, chi, phi = comps.T
                self.waves[i] = np.stack([a, w, k, k * np.cos(chi), k * np.sin(chi), np.cos(chi), np.sin(chi), phi],
                                         axis=1)
            if c.fault is not None:
                self._reset_fault(i, rng)
        self.wave_state[idx] = 0.0
        faults[idx] = _kernels.healthy_faults(len(idx), self.n_act)
        if c.navigation is not None:
            ok.navigation_reset(idx, state, self.nav_cfg, self.sens_cfg, self.truth, self.bias, self.held, self.valid,
                                self.bad, self.est, self.est_P, self.hist, self.fix, self.rng)
        self._reset_info(idx, state, info)

    def _reset_current(self, i: int, rng: np.random.Generator) -> None:
        m = self.conditions.current
        heading = rng.uniform(-np.pi, np.pi) if m.heading is None else m.heading
        mean = np.array([m.speed_mean, 0.0, heading])
        lo = np.array([m.speed_min, -m.vertical_max, heading - m.heading_max_deviation])
        hi = np.array([m.speed_max, m.vertical_max, heading + m.heading_max_deviation])
        std = np.array([m.speed_std, m.vertical_std, m.heading_std])
        self.cur_env[i] = np.concatenate([mean, lo, hi, np.zeros(3)])
        self.cur_x[i] = np.clip(mean + std * rng.standard_normal(3), lo, hi)  # stationary start, saturated

    def _reset_fault(self, i: int, rng: np.random.Generator) -> None:
        f = self.conditions.fault
        self.fault_mask[i] = False
        self.fault_loss[i] = 0.0
        self.fault_onset[i] = -1
        if rng.uniform() < f.probability:
            which = rng.choice(self.n_act, f.n_thrusters, replace=False)
            self.fault_mask[i, which] = True
            self.fault_loss[i, which] = rng.uniform(f.loss_min, f.loss_max, f.n_thrusters)
            self.fault_onset[i] = max(0, _steps(rng.uniform(f.onset_min, f.onset_max), self.dt))

    def _reset_info(self, idx: np.ndarray, state: np.ndarray, info: np.ndarray) -> None:
        sl = self.info_slices
        info[idx, sl["current"]] = 0.0
        info[idx, sl["wave_velocity"]] = 0.0
        if "raw_eta" in sl:
            held = self.held[idx]
            info[idx, sl["raw_eta"]] = np.concatenate([held[:, ok.S_USBL, :2], held[:, ok.S_DEPTH, :1],
                                                       held[:, ok.S_AHRS]], axis=1)
            info[idx, sl["raw_nu"]] = np.concatenate([held[:, ok.S_DVL], held[:, ok.S_GYRO]], axis=1)
            info[idx, sl["sensor_valid"]] = self.valid[idx]
            variance = np.empty((len(idx), 12))
            ok.navigation_variance(idx, self.est, self.est_P, variance)
            info[idx, sl["estimate_variance"]] = variance
        if "fault_active" in sl:
            info[idx, sl["fault_active"]] = 0.0
            info[idx, sl["thruster_gain"]] = 1.0
            info[idx, sl["thruster_stuck"]] = 0.0

    def observe(self, rows: np.ndarray, out: np.ndarray) -> None:
        """``out[r, :12]`` = the sensor-based observation of environment ``rows[r]`` (reset observations)."""
        if self.replaces_observation:
            ok.navigation_observe(np.asarray(rows, dtype=np.int64), self.mode, self.held, self.est, out)

    # ------------------------------------------------------------------ step
    def step(self, active: np.ndarray, action: np.ndarray, vehicle_args: tuple, base: np.ndarray) -> bool:
        """The whole control period in one compiled call (:func:`rov_gym._ocean_kernels.ocean_step_serial`): faults
        due, fluid rows, the vehicle's step with ``vehicle_args`` (the arguments of
        :func:`rov_gym._kernels.control_step_serial` after ``active, action``), sensors, filter, observation and
        ``info``. ``base``: the scenario's own current (NED). False if an action is not finite (nothing changed)."""
        return self._step_kernel.kernel_for(self.n)(active, action, *vehicle_args, base, *self._step_args)

    def fluid_stage(self, active: np.ndarray, step_count: np.ndarray, state: np.ndarray, base: np.ndarray,
                    fluid: np.ndarray, faults: np.ndarray, u: np.ndarray, info: np.ndarray) -> None:
        """The step's first stages alone, the faults due and the fluid rows of the coming period (tests drive the
        fluid models without a vehicle)."""
        ok._start_faults(0, self.n, active, step_count, self.fault_onset, self.fault_mask, self.fault_loss,
                         self._stuck, u, faults)
        ok.fluid_step_serial(active, step_count, state, self.dt, self.cur_cfg, self.cur_env, self.cur_x, self.wave_cfg,
                             self.waves, self.wave_state, self.rng, base, fluid, self.icol, info)
