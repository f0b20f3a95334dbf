"""The batched simulator behind both the single and the vector environment.

One :class:`BatchSimulator` advances N vehicles in one compiled call. The single
environment is the N = 1 case of the same code, so "N single envs with the same
seeds" and "one vector env" are equal by construction up to floating-point
evaluation order, and tested to be.

Randomness: every random draw of environment ``i`` comes from its own generator
``rngs[i]`` in a fixed order at reset (plant, current, initial pose, first noise
block), and the sensor noise thereafter from the same generator, one block of
:data:`NOISE_BLOCK` steps at a time; so a run does not depend on how
environments are batched.
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Sequence

import numpy as np

from rov_gym import _kernels, validation
from rov_gym.actuators import Actuator, make_actuator
from rov_gym.kernel_dispatch import SerialOrThreaded
from rov_gym.kinetics import pack_params
from rov_gym.ocean_sim import OceanRuntime
from rov_gym.params import VehicleParams, load_vehicle
from rov_gym.references import (
    FAMILIES,
    MIXED,
    ReferenceFamily,
    ReferenceRows,
    TableRows,
    check_feasible,
    is_family_name,
    make_rows,
    rows_for,
)
from rov_gym.references.user import is_import_name, load_reference
from rov_gym.scenarios import Randomization, Scenario
from rov_gym.spaces import OBS_DIM
from rov_gym.trajectories import TRAJECTORIES, Trajectory, make_trajectory

NOISE_BLOCK = 256
#: The arrays of an ``info`` dict in a row of :attr:`BatchSimulator.last_info`.
INFO_SLICES = {"eta": slice(_kernels.INFO_ETA, _kernels.INFO_ETA + 6),
               "nu": slice(_kernels.INFO_NU, _kernels.INFO_NU + 6),
               "eta_d": slice(_kernels.INFO_ETA_D, _kernels.INFO_ETA_D + 6),
               "tau_request": slice(_kernels.INFO_TAU_REQUEST, _kernels.INFO_TAU_REQUEST + 6),
               "tau_applied": slice(_kernels.INFO_TAU_APPLIED, _kernels.INFO_TAU_APPLIED + 6)}


def _as_batch(value: np.ndarray | Sequence[float] | None, n: int, name: str) -> np.ndarray | None:
    if value is None:
        return None
    arr = validation.real_array(value, name)
    if arr.shape == (6,):
        arr = np.broadcast_to(arr, (n, 6))
    if arr.shape != (n, 6):
        raise ValueError(f"{name} must be 6 finite values or an array of shape ({n}, 6), got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be 6 finite values or an array of shape ({n}, 6), got "
                         f"{validation.describe(value)}")
    return arr


def _non_finite_action() -> None:
    raise ValueError(_kernels.NON_FINITE_ACTION)


def _check_randomization(rnd: Randomization, vehicle: VehicleParams) -> None:
    """Refuse (at construction, not at the first reset) a W - B shift that can make the buoyancy negative."""
    lowest = vehicle.buoyancy * (1.0 - rnd.mass_rel)
    if rnd.weight_minus_buoyancy > lowest:
        raise ValueError(f"randomization.weight_minus_buoyancy must be in [0, {lowest:g}] N for vehicle "
                         f"{vehicle.name!r} (buoyancy {vehicle.buoyancy:g} N, mass_rel {rnd.mass_rel:g}), got "
                         f"{rnd.weight_minus_buoyancy:g}: a larger shift can make the buoyancy negative")


def make_reference_rows(scenario: Scenario, trajectory: Trajectory | ReferenceFamily | str | None, n: int,
                        vehicle: VehicleParams, actuator: Actuator) -> ReferenceRows:
    """The reference source of ``n`` environments: the given trajectory or family, else the scenario's.

    ``trajectory`` (or, when ``None``, ``scenario.trajectory``) is a reference object, a pose callable, or a name:
    a bundled trajectory (``"helix"``), a family (``"survey"``, ``"mixed"``) or ``"module:Name"`` to import.
    A user's reference (an object or an imported one) is checked with :func:`rov_gym.check_feasible` (a warning).

    A reference of time alone is tabulated once on the episode grid (``n_steps + 1`` rows for all
    environments); a family draws a parameter row per environment at reset (:mod:`rov_gym.references`).
    """
    n_steps, dt = scenario.n_steps, float(scenario.dt)
    kwargs = scenario.trajectory_kwargs if trajectory is None else {}
    if trajectory is None:
        trajectory = scenario.trajectory
    user = not isinstance(trajectory, str) or is_import_name(trajectory)
    if isinstance(trajectory, str) and is_import_name(trajectory):
        trajectory, kwargs = load_reference(trajectory, kwargs), {}
    if isinstance(trajectory, str) and is_family_name(trajectory):
        return make_rows(trajectory, kwargs, n, n_steps, dt)
    if isinstance(trajectory, ReferenceFamily):
        return rows_for(trajectory, n, n_steps, dt)
    if isinstance(trajectory, str) and trajectory not in TRAJECTORIES:
        raise ValueError(f"unknown trajectory {trajectory!r}; valid names: {sorted(TRAJECTORIES)}, the families "
                         f"{sorted(FAMILIES)}, {MIXED!r}, or 'module:Name' of your own")
    traj = make_trajectory(trajectory, **kwargs)
    # The reference depends on time only, and time is step * dt: tabulate it once.
    table = np.ascontiguousarray(np.concatenate(traj.evaluate(np.arange(n_steps + 1) * dt), axis=-1))
    if table.shape != (n_steps + 1, 18) or not np.all(np.isfinite(table)):
        raise ValueError("the trajectory must return finite values of shape (T, 6) within the scenario's duration")
    if user:
        warn_if_infeasible(scenario, vehicle, actuator, (table[:, :6], table[:, 6:12], table[:, 12:]))
    return TableRows(table, n, n_steps, dt)


def warn_if_infeasible(scenario: Scenario, vehicle: VehicleParams, actuator: Actuator,
                       samples: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    """Warn (once per simulator) when a user's reference asks more than the scenario's vehicle and actuator give
    (:func:`rov_gym.check_feasible`, with the scenario's largest current as the margin)."""
    rnd = scenario.randomization
    current = float(np.linalg.norm(scenario.current_ned[:2]))
    if rnd is not None:
        current += rnd.current_speed_max * (1.0 + rnd.current_variation)
    report = check_feasible(samples, vehicle, actuator, current_speed=current)
    if not report.ok:
        warnings.warn(f"the reference of scenario {scenario.name!r} asks more than the vehicle can give: "
                      + "; ".join(report.violations()), stacklevel=3)


class BatchSimulator:
    """N BlueROV2s on one scenario: state, actuator, reference, disturbances, reward.

    Args:
        scenario: The scenario (see :mod:`rov_gym.scenarios`).
        num_envs: Number of vehicles N.
        trajectory: Optional trajectory (object or pose callable) or
            :class:`~rov_gym.references.ReferenceFamily` overriding ``scenario.trajectory``.
        vehicle: Optional :class:`VehicleParams` overriding ``scenario.vehicle``.
    """

    def __init__(self, scenario: Scenario, num_envs: int, *, trajectory: Trajectory | None = None,
                 vehicle: VehicleParams | None = None) -> None:
        self.n = validation.integer(num_envs, "num_envs", minimum=1)
        self.scenario = scenario
        self.vehicle = vehicle if vehicle is not None else load_vehicle(scenario.vehicle)
        if scenario.randomization is not None:
            _check_randomization(scenario.randomization, self.vehicle)
        self.actuator: Actuator = make_actuator(
            scenario.actuator, **({"wrench_limit": scenario.wrench_limit} if scenario.actuator == "ideal" else {}))
        self.dt = float(scenario.dt)
        self.n_steps = scenario.n_steps
        # Refuse before allocating: per env the noise block and a few copies of state and observation.
        rnd = scenario.randomization
        noise_floats = NOISE_BLOCK * 12 if rnd is not None and rnd.has_noise else 0
        per_env = 8 * (noise_floats + 4 * (_kernels.NAV_STATES + self.actuator.n_states) + 4 * OBS_DIM + 128)
        validation.check_size("num_envs", self.n * per_env + 8 * 18 * (self.n_steps + 1),
                              validation.MAX_ALLOCATION_BYTES, "bytes of simulator state",
                              f"use fewer environments than {self.n} or shorter episodes")
        self.action_scale = self.actuator.wrench_limits
        #: Each environment's reference, one (N, 18) block per step (rov_gym.references.rows).
        self.reference_rows = make_reference_rows(scenario, trajectory, self.n, self.vehicle, self.actuator)
        rnd = scenario.randomization
        self._randomized = rnd is not None
        cond = scenario.conditions
        # Sensors (raw samples or the estimate) replace the observation noise of the randomisation.
        self._noise = rnd is not None and rnd.has_noise and not (cond is not None and cond.replaces_observation)
        self._noise_std = rnd.noise_std if self._noise else None
        self._varying_current = rnd is not None and rnd.current_speed_max > 0
        n, n_act = self.n, self.actuator.n_states
        self.state = np.zeros((n, _kernels.NAV_STATES + n_act))
        self.params = np.tile(pack_params(self.vehicle), (n, 1))
        self.step_count = np.zeros(n, dtype=np.int64)
        self.u = np.zeros((n, self.actuator.n_actuators))
        # Outputs the kernel writes, packed (one argument each) and exposed as views.
        self._taus = np.zeros((2, n, 6))
        self.tau_request, self.tau_applied = self._taus[0], self._taus[1]
        self._flags = np.zeros((4, n), dtype=bool)  # saturated, diverged, pitch_singular, truncated
        self.saturated, self.diverged, self.pitch_singular = self._flags[0], self._flags[1], self._flags[2]
        #: ``step_count >= n_steps`` and not diverged, after each environment's last step (the kernel's flag).
        self.truncated_flags = self._flags[3]
        self.current_base = np.broadcast_to(np.asarray(scenario.current_ned, dtype=float), (n, 3)).copy()
        # The fluid at each vehicle, held over a control period: velocity and acceleration in NED (_kernels.CUR_*).
        self.fluid = np.zeros((n, _kernels.CURRENT_SIZE))
        self.fluid[:, _kernels.CUR_VELOCITY:_kernels.CUR_VELOCITY + 3] = self.current_base
        self.faults = _kernels.healthy_faults(n, self.actuator.n_actuators)
        self.current_params = np.zeros((n, 4))  # mean speed, heading, phase of speed, phase of heading
        self.noise_block = np.zeros((n, NOISE_BLOCK, 12)) if self._noise else None
        self._step_kernel = SerialOrThreaded(_kernels.control_step_serial, _kernels.control_step_parallel)
        self._all_active = np.ones(n, dtype=bool)
        self.last_reward = np.zeros(n)
        # The last observation and info rows (true eta, nu, eta_d, requested and applied wrench; INFO_SLICES).
        # Every step writes them into fresh arrays, which the environments hand out without copying; a
        # handed-out array is never written again (writers go through _writable_outputs: copy on write).
        self.ocean = None if cond is None else OceanRuntime(cond, n, self.dt, self.actuator.n_actuators,
                                                            _kernels.INFO_SIZE)
        #: The arrays of an ``info`` dict in a row of :attr:`last_info` (:data:`INFO_SLICES` and the ocean's).
        self.info_slices: dict[str, slice | int] = dict(INFO_SLICES)
        info_size = _kernels.INFO_SIZE
        if self.ocean is not None:
            self.info_slices.update(self.ocean.info_slices)
            info_size = self.ocean.info_end
        self.last_obs = np.zeros((n, OBS_DIM))
        self.last_info = np.zeros((n, info_size))
        self._outputs_handed_out = False
        self._spare_outputs: tuple[np.ndarray, np.ndarray] | None = None
        # The kernel's static arguments, packed (fewer arguments: a cheaper call, which a single env feels).
        act, w = self.actuator, scenario.reward
        self._cfg = _kernels.pack_step_config(
            self.dt, scenario.substeps, float(act.D),
            [scenario.max_position_error, scenario.max_speed, scenario.max_pitch],
            [w.w_position, w.w_attitude, w.w_effort, w.divergence_penalty], self.action_scale, self._noise_std,
            self.n_steps)
        self._mats = np.ascontiguousarray(np.stack([act.pseudo_inverse_T, act.allocation]))
        self._u_lim = np.ascontiguousarray(np.stack([act.u_min, act.u_max]))
        self._act_k = np.ascontiguousarray(np.concatenate([act.A, act.B.reshape(-1, 1), act.C.reshape(-1, 1)], axis=1))
        self._noise_block_k = self.noise_block if self._noise else np.zeros((n, 1, 12))

    # ------------------------------------------------------------------ reset
    def reset_envs(self, idx: np.ndarray, rngs: Sequence[np.random.Generator], eta0: np.ndarray | None = None,
                   nu0: np.ndarray | None = None) -> None:
        """Reset the environments ``idx`` (integer indices), drawing from ``rngs[i]`` for each ``i`` in ``idx``."""
        sc, rnd = self.scenario, self.scenario.randomization
        eta0 = _as_batch(eta0, self.n, "eta0")
        nu0 = _as_batch(nu0, self.n, "nu0")
        base_eta = np.asarray(sc.eta0, dtype=float)
        base_nu = np.asarray(sc.nu0, dtype=float)
        for i in np.asarray(idx, dtype=np.int64):
            rng = rngs[i]
            eta_i = base_eta.copy() if eta0 is None else eta0[i].copy()
            if rnd is not None:
                plant = self._draw_plant(rng, rnd)
                self.params[i] = pack_params(plant)
                speed, heading, ph1, ph2 = (rng.uniform(0.0, rnd.current_speed_max), rng.uniform(-np.pi, np.pi),
                                            rng.uniform(-np.pi, np.pi), rng.uniform(-np.pi, np.pi))
                self.current_params[i] = (speed, heading, ph1, ph2)
                offset = np.concatenate([rng.uniform(-1, 1, 3) * rnd.initial_position,
                                         rng.uniform(-1, 1, 3) * rnd.initial_attitude])
                if eta0 is None:
                    eta_i += offset
                if self._noise:
                    self.noise_block[i] = rng.standard_normal((NOISE_BLOCK, 12))
            self.state[i, :6] = eta_i
            self.state[i, 6:12] = base_nu if nu0 is None else nu0[i]
        # Actuators start at rest, producing no thrust.
        self.state[idx, _kernels.NAV_STATES:] = 0.0
        self.u[idx] = 0.0
        self.tau_request[idx] = 0.0
        self.tau_applied[idx] = 0.0
        self.saturated[idx] = False
        self._flags[3, idx] = False  # not truncated
        self.step_count[idx] = 0
        idx = np.asarray(idx, dtype=np.int64)
        self.reference_rows.reset(idx, rngs)  # the reference's draws come after the plant's, current's, noise's
        self._writable_outputs()
        if self.ocean is not None:
            self.ocean.reset(idx, rngs, self.state, self.faults, self.last_info)
        self.last_info[idx, INFO_SLICES["eta"]] = self.state[idx, :6]
        self.last_info[idx, INFO_SLICES["nu"]] = self.state[idx, 6:12]
        self.last_info[idx, INFO_SLICES["eta_d"]] = self.reference_rows.rows(idx, self.step_count[idx])[:, :6]
        self.last_info[idx, INFO_SLICES["tau_request"]] = 0.0  # no wrench requested or applied yet
        self.last_info[idx, INFO_SLICES["tau_applied"]] = 0.0

    def _writable_outputs(self) -> None:
        """Copy :attr:`last_obs` / :attr:`last_info` before writing into them if they were handed out."""
        if self._outputs_handed_out:
            self.last_obs, self.last_info = self.last_obs.copy(), self.last_info.copy()
            self._outputs_handed_out = False

    def _fresh_outputs(self) -> tuple[np.ndarray, np.ndarray]:
        """Arrays for this step's observation and info rows that nobody else holds.

        The step before last's arrays if their only reference is ours (the caller has dropped them and
        every view of them, as a loop that rebinds ``obs, ..., info = env.step(a)`` does), else new
        ones: new 1-MB arrays cost page faults on every step, about as much as the step of 1000 envs.
        """
        spare, self._spare_outputs = self._spare_outputs, None
        # the references left: the tuple `spare`, and getrefcount's argument
        if spare is not None and sys.getrefcount(spare[0]) == 2 and sys.getrefcount(spare[1]) == 2:
            return spare
        return np.empty_like(self.last_obs), np.empty_like(self.last_info)

    def hand_out_outputs(self) -> tuple[np.ndarray, np.ndarray]:
        """``(last_obs, last_info)`` for a caller to return as they are: the simulator never writes them again."""
        self._outputs_handed_out = True
        return self.last_obs, self.last_info

    def flags_copy(self) -> np.ndarray:
        """A copy of ``[saturated, diverged, pitch_singular, truncated]`` ``(4, N)`` bool (one copy for all).

        ``truncated``: the environment reached the scenario's duration on its last step and did not diverge.
        """
        return self._flags.copy()

    def set_observations(self, idx: np.ndarray) -> None:
        """``last_obs[idx] = observe(idx)`` (after a reset)."""
        self._writable_outputs()
        self.last_obs[idx] = self.observe(idx)

    def _draw_plant(self, rng: np.random.Generator, rnd: Randomization) -> VehicleParams:
        v = self.vehicle
        lin = v.linear_damping * (1 + rng.uniform(-1, 1, 6) * rnd.damping_rel)
        quad = v.quadratic_damping * (1 + rng.uniform(-1, 1, 6) * rnd.damping_rel)
        added = v.added_mass * (1 + rng.uniform(-1, 1, 6) * rnd.added_mass_rel)
        mass_factor = 1 + rng.uniform(-1, 1) * rnd.mass_rel
        wb_shift = rng.uniform(-1, 1) * rnd.weight_minus_buoyancy
        # Mass scales weight and inertia with it; the W - B shift goes to the buoyancy.
        return v.replace(mass=v.mass * mass_factor, weight=v.weight * mass_factor, inertia=v.inertia * mass_factor,
                         buoyancy=v.buoyancy * mass_factor - wb_shift, linear_damping=lin, quadratic_damping=quad,
                         added_mass=added)

    # ------------------------------------------------------------------ step
    def current(self) -> np.ndarray:
        """Current in NED ``(N, 3)`` at mid-period of each environment's current step ``k``, i.e. at
        ``t = (k + 1/2) dt``: the current held over the coming control period."""
        if not self._varying_current:
            return self.current_base
        return self._sinusoidal_current(np.empty((self.n, 3)))

    def _sinusoidal_current(self, out: np.ndarray) -> np.ndarray:
        """``out[:, :3]`` = :meth:`current` of a varying current (``out`` ``(N, >= 3)``, the other columns kept)."""
        rnd = self.scenario.randomization
        _kernels.sinusoidal_current(self.step_count, self.dt, self.current_params, self.current_base,
                                    2 * np.pi / rnd.current_period, rnd.current_variation, rnd.current_turn, out)
        return out

    def step(self, action: np.ndarray, rngs: Sequence[np.random.Generator] | None = None,
             active: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Advance all environments by one control period with normalised actions ``(N, 6)``.

        One compiled call does the whole period: clip, allocate and saturate, RK4, applied
        wrench, divergence checks, reward (:attr:`last_reward`) and the next observation
        (:attr:`last_obs`). ``rngs`` (one generator per environment) supply the next block of
        sensor noise when a block runs out; required only for scenarios with noise.
        ``active`` (bool ``(N,)``, default all): environments to advance; the others are
        left untouched (their outputs keep the previous values).

        Returns ``(diverged, pitch_singular)`` boolean arrays; diverged environments keep
        their pre-step state so that nothing non-finite leaves the simulator.
        """
        action = validation.real_array(action, "action")
        if action.shape != (self.n, 6):
            if self.n == 1 and action.shape == (6,):
                action = action[None]
            else:
                raise ValueError(f"action must have shape ({self.n}, 6), got {action.shape}")
        return self.advance(action, rngs, active)

    def advance(self, action: np.ndarray, rngs: Sequence[np.random.Generator] | None = None,
                active: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`step` for an ``action`` that is already a float64 ``(N, 6)`` array (the environments' fast path)."""
        if active is None:
            active = self._all_active
        if self._noise:
            # The observation after this step starts a new noise block: draw it now (the call refuses a
            # non-finite action first, before any draw; the step kernels check it too, for the other scenarios).
            for i in _kernels.noise_blocks_due(self.step_count, active, NOISE_BLOCK, action):
                if rngs is None:
                    raise ValueError("rngs are required to draw sensor noise in this scenario")
                self.noise_block[i] = rngs[i].standard_normal((NOISE_BLOCK, 12))
        if self._varying_current and self.ocean is None:
            self._sinusoidal_current(self.fluid)  # velocity columns (CUR_VELOCITY = 0), in place
        obs, info = self._fresh_outputs()
        if active is not self._all_active:  # the environments not stepped keep their outputs
            idle = ~active
            obs[idle], info[idle] = self.last_obs[idle], self.last_info[idle]
        ref = self.reference_rows.next_rows(self.step_count)  # every environment's reference after this step
        vehicle_args = (self._cfg, self._mats, self._u_lim, self._act_k, self.state, self.u, self.faults, self.params,
                        self.fluid, self.step_count, ref, self._noise_block_k, self._taus, self._flags,
                        self.last_reward, obs, info)
        if self.ocean is not None:
            stepped = self.ocean.step(active, action, vehicle_args, self.current())
        else:
            stepped = self._step_kernel.kernel_for(self.n)(active, action, *vehicle_args)
        if not stepped:
            _non_finite_action()
        self.reference_rows.commit(active)
        self._spare_outputs = (self.last_obs, self.last_info)
        self.last_obs, self.last_info, self._outputs_handed_out = obs, info, False
        return self.diverged, self.pitch_singular

    # ------------------------------------------------------------------ outputs
    def reference(self) -> np.ndarray:
        """``[eta_d, eta_d_dot, eta_d_ddot]`` (N, 18) at each environment's current time."""
        return self.reference_rows.rows(np.arange(self.n), self.step_count)

    @property
    def time(self) -> np.ndarray:
        return self.step_count * self.dt

    def observe(self, idx: np.ndarray | slice = slice(None)) -> np.ndarray:
        """Observations (len(idx), 31) of the layout in :mod:`rov_gym.spaces`."""
        obs = np.empty((self.n, OBS_DIM))[idx]
        nav = self.state[idx, :12]
        if self._noise:
            k = self.step_count[idx] % NOISE_BLOCK
            rows = np.arange(self.n)[idx]
            nav = nav + self._noise_std * self.noise_block[rows, k]
        obs[:, :12] = nav
        obs[:, 12:30] = self.reference_rows.rows(np.arange(self.n)[idx], self.step_count[idx])
        obs[:, 30] = self.step_count[idx] * self.dt
        if self.ocean is not None:
            self.ocean.observe(np.arange(self.n)[idx], obs)
        return obs

    def truncated(self) -> np.ndarray:
        """Environments that reached the scenario's duration, ``(N,)`` bool."""
        return self.step_count >= self.n_steps
