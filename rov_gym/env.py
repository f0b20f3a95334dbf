"""``ROVTrack-v0``: one BlueROV2 tracking a reference (Gymnasium environment).

Spaces
------
* Observation: ``Box(-inf, inf, (31,), float64)``, layout in :mod:`rov_gym.spaces`
  (pose, body velocity, reference pose and its two derivatives, time).
* Action: ``Box(-1, 1, (6,), float32)``, a normalised body wrench. The requested wrench
  is ``tau = clip(a, -1, 1) * env.action_scale`` (N, N·m); ``action_scale`` is the
  actuator's reach per DOF (the ``ideal`` box, or what the 8 thrusters give in each DOF
  alone). :meth:`ROVTrackEnv.wrench_to_action` / :meth:`ROVTrackEnv.action_to_wrench`
  convert. Thrusters then saturate and lag; ``info["tau_applied"]`` is what acts.

Reward (:class:`rov_gym.scenarios.RewardConfig`)
------------------------------------------------
``r = -(w_position |p - p_d|^2 + w_attitude |ssa(Theta - Theta_d)|^2 + w_effort |a|^2)`` on the
true state after the step, minus ``divergence_penalty`` on the step that diverges.

Episode end
-----------
``terminated`` when the simulation diverges (non-finite state, position error beyond
``max_position_error``, speed beyond ``max_speed``, or ``|theta| > max_pitch`` near the
Euler singularity); ``info["diverged"]`` / ``info["pitch_singular"]`` say so, and the state
is the last finite one. ``truncated`` at the scenario's duration.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rov_gym import validation
from rov_gym._kernels import copy_action, fill_info_row
from rov_gym.kinematics import ssa
from rov_gym.ocean_sim import BOOL_INFO_KEYS
from rov_gym.params import VehicleParams
from rov_gym.scenarios import Scenario, get_scenario
from rov_gym.simulator import BatchSimulator
from rov_gym.spaces import DOF_NAMES, OBS_DIM
from rov_gym.trajectories import Trajectory

RESET_OPTIONS = ("eta0", "nu0")


def build_simulator(scenario: str | Scenario, num_envs: int, trajectory: Trajectory | None,
                    vehicle: str | VehicleParams | None, overrides: dict[str, Any]) -> BatchSimulator:
    """The simulator of a scenario given by name or object, with field overrides."""
    if isinstance(vehicle, str):
        overrides = {**overrides, "vehicle": vehicle}
        vehicle = None
    elif vehicle is not None and not isinstance(vehicle, VehicleParams):
        raise TypeError(f"vehicle must be a name or a VehicleParams, got {type(vehicle).__name__}")
    sc = get_scenario(scenario, **overrides)
    return BatchSimulator(sc, num_envs, trajectory=trajectory, vehicle=vehicle)


def check_reset_options(options: dict[str, Any] | None, allowed: Sequence[str] = RESET_OPTIONS) -> dict[str, Any]:
    """``reset``'s ``options``: ``None`` or a dict with keys from ``allowed`` (a copy)."""
    return validation.option_dict(options, allowed, "reset options")


class ScenarioAttributes:
    """What a controller or a script needs to know about the environment (shared by single and vector env)."""

    sim: BatchSimulator

    @property
    def scenario(self) -> Scenario:
        """The scenario this environment runs."""
        return self.sim.scenario

    @property
    def vehicle(self) -> VehicleParams:
        """The nominal vehicle parameters (before any per-episode randomisation)."""
        return self.sim.vehicle

    @property
    def dt(self) -> float:
        """Control period (s)."""
        return self.sim.dt

    @property
    def tc(self) -> float:
        """The scenario's predefined time ``Tc`` (s)."""
        return float(self.sim.scenario.tc)

    @property
    def n_steps(self) -> int:
        """Steps in one episode."""
        return self.sim.n_steps

    @property
    def action_scale(self) -> np.ndarray:
        """Wrench per unit action, ``(6,)`` (N, N·m)."""
        return self.sim.action_scale.copy()

    def episode_parameters(self) -> dict[str, np.ndarray]:
        """What randomisation drew for the current episodes (copies, one row per environment).

        ``plant``: the packed plant parameters (:func:`rov_gym.kinetics.pack_params` layout);
        ``current``: the current's mean speed, heading and phases, and the constant part in NED.
        Two episodes with equal parameters and seeds see identical disturbances.
        """
        sim = self.sim
        return {"plant": sim.params.copy(),
                "current": np.concatenate([sim.current_params, sim.current_base], axis=1)}

    def wrench_to_action(self, tau: np.ndarray) -> np.ndarray:
        """Normalised action for a body wrench ``(..., 6)`` (not clipped: |a| > 1 means out of reach)."""
        return np.asarray(tau, dtype=float) / self.sim.action_scale

    def action_to_wrench(self, action: np.ndarray) -> np.ndarray:
        """Requested body wrench ``(..., 6)`` for a normalised action (clipped to [-1, 1] as ``step`` does)."""
        return np.clip(np.asarray(action, dtype=float), -1.0, 1.0) * self.sim.action_scale


def observation_space() -> spaces.Box:
    return spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float64)


def action_space() -> spaces.Box:
    return spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float32)


class _InfoSlot:
    """One step's ``info`` dict and the two buffers its arrays view (a copy of the simulator's info row, and that
    row's 0/1 flags as booleans)."""

    __slots__ = ("row", "flags", "info", "views", "free_counts", "n_keys")

    def __init__(self, parts: list[tuple[str, slice | int, bool]], row_size: int, n_scalar_keys: int) -> None:
        self.row = np.empty(row_size)
        self.flags = np.empty(row_size, dtype=bool)
        self.info: dict[str, Any] = {}
        for key, part, flag in parts:
            if isinstance(part, slice):
                self.info[key] = (self.flags if flag else self.row)[part]
        self.views = tuple(self.info.values())
        self.n_keys = len(self.info) + n_scalar_keys
        # the reference counts while only this slot holds the arrays (its dict, and for the buffers the views)
        self.free_counts = self._counts()

    def _counts(self) -> tuple[int, ...]:
        return (sys.getrefcount(self.info), sys.getrefcount(self.row), sys.getrefcount(self.flags),
                *map(sys.getrefcount, self.views))

    def is_free(self) -> bool:
        """Whether the caller has dropped the dict, every array in it and every view of them (so that writing the
        buffers changes nothing anyone holds), and left the dict's keys as they were."""
        return len(self.info) == self.n_keys and self._counts() == self.free_counts


class ROVTrackEnv(ScenarioAttributes, gym.Env):
    """One BlueROV2 tracking a reference trajectory.

    Args:
        scenario: A name from :func:`rov_gym.scenarios.available_scenarios` or a
            :class:`~rov_gym.scenarios.Scenario`.
        render_mode: ``None``, ``"rgb_array"`` (a matplotlib frame: 3-D path and errors)
            or ``"human"`` (the same frame in a window, refreshed ``render_fps`` times per
            simulated second).
        trajectory: A trajectory object overriding the scenario's (``evaluate(t) -> (p, v, a)``).
        vehicle: A bundled vehicle name or :class:`VehicleParams` overriding the scenario's.
        **overrides: Any :class:`Scenario` field (``dt=0.01``, ``tc=7.0``, ``actuator="ideal"``...).

    ``reset(seed=..., options={"eta0": [...], "nu0": [...]})`` starts from a given state.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(self, scenario: str | Scenario = "paper-example-2", render_mode: str | None = None, *,
                 trajectory: Trajectory | None = None, vehicle: str | VehicleParams | None = None,
                 **overrides: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.sim = build_simulator(scenario, 1, trajectory, vehicle, overrides)
        self.render_mode = render_mode
        self.observation_space = observation_space()
        self.action_space = action_space()
        self._history: list[np.ndarray] = []
        self._rngs: list[np.random.Generator] | None = None
        self._renderer = None
        self._render_every = max(1, int(round(1.0 / (self.metadata["render_fps"] * self.dt))))
        # (key, part of the info row, whether the part holds 0/1 flags handed out as booleans)
        self._info_parts = [(key, part, key in BOOL_INFO_KEYS) for key, part in self.sim.info_slices.items()]
        # the scalar parts of the info row: (key, column, whether a flag)
        self._info_scalars = [(key, part, flag) for key, part, flag in self._info_parts if not isinstance(part, slice)]
        # info dicts of the last two steps: the one before last is reused when its caller has let it go (a loop
        # that rebinds `info = env.step(a)[4]` does), since building a dict of views costs as much as the physics
        self._info_slot: _InfoSlot | None = None
        self._spare_info_slot: _InfoSlot | None = None
        self._action = np.zeros((1, 6))  # the action row handed to the simulator, rewritten every step

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=validation.seed(seed))
        options = check_reset_options(options)
        self._rngs = [self.np_random]
        self.sim.reset_envs(np.array([0]), self._rngs, eta0=options.get("eta0"), nu0=options.get("nu0"))
        self._history = []
        self._record()
        info = self._outcome(np.zeros(1, dtype=bool), np.zeros(1, dtype=bool))[0]
        if self.render_mode == "human":
            self.render()
        return self.sim.observe()[0], info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        # The per-step path is kept thin: one compiled call (which also checks that the action is finite),
        # no copies (the outputs are fresh arrays every step). A float array of shape (6,) goes straight into
        # the simulator's action row (which nothing holds between steps); anything else is validated first.
        fast = type(action) is np.ndarray and action.shape == (6,) and action.dtype.char in "fd"
        copy_action(action if fast else validation.real_array(action, "action", (6,)), self._action)
        sim = self.sim
        diverged, pitch = sim.advance(self._action, self._rngs)
        info, reward, truncated = self._outcome(diverged, pitch)
        terminated = info["diverged"]
        if self.render_mode is not None:
            self._record()
            if self.render_mode == "human" and (sim.step_count[0] % self._render_every == 0
                                                or terminated or truncated):
                self.render()
        obs = sim.hand_out_outputs()[0][0]  # a view of the step's fresh array, never written again
        return obs, reward, terminated, truncated, info

    def _outcome(self, diverged: np.ndarray, pitch: np.ndarray) -> tuple[dict[str, Any], float, bool]:
        """The info dict, the reward and ``truncated`` of the last step (``diverged``, ``pitch``: its flags)."""
        sim = self.sim
        slot, self._spare_info_slot = self._spare_info_slot, self._info_slot
        if slot is None or not slot.is_free():
            slot = _InfoSlot(self._info_parts, sim.last_info.shape[1], 4 + len(self._info_scalars))
        self._info_slot = slot
        info = slot.info
        info["t"], info["saturated"], info["diverged"], info["pitch_singular"], truncated, reward = fill_info_row(
            sim.last_info, slot.row, slot.flags, sim.saturated, diverged, pitch, sim.truncated_flags, sim.last_reward,
            sim.step_count, sim.dt)
        for key, col, flag in self._info_scalars:
            info[key] = bool(slot.flags[col]) if flag else float(slot.row[col])
        return info, reward, truncated

    # ------------------------------------------------------------------ rendering
    def _record(self) -> None:
        if self.render_mode is not None:
            self._history.append(np.concatenate([[self.sim.time[0]], self.sim.state[0, :6],
                                                 self.sim.reference()[0, :6]]))

    def render(self) -> np.ndarray | None:
        """An RGB frame (``rgb_array``) or a window refresh (``human``)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self._renderer is None:
            self._renderer = _Renderer(interactive=self.render_mode == "human")
        frame = self._renderer.draw(np.asarray(self._history))
        return frame if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class _Renderer:
    """A matplotlib figure: 3-D path against the reference, and the errors against time."""

    def __init__(self, interactive: bool) -> None:
        import matplotlib

        if not interactive:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        self.plt = plt
        self.interactive = interactive
        self.fig = plt.figure(figsize=(8, 4), dpi=80)
        self.ax3d = self.fig.add_subplot(1, 2, 1, projection="3d")
        self.ax_err = self.fig.add_subplot(1, 2, 2)

    def draw(self, hist: np.ndarray) -> np.ndarray:
        t, eta, ref = hist[:, 0], hist[:, 1:7], hist[:, 7:13]
        ax, ae = self.ax3d, self.ax_err
        ax.cla()
        ae.cla()
        ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], "k--", lw=1, label="reference")
        ax.plot(eta[:, 0], eta[:, 1], eta[:, 2], "C0", lw=1.5, label="vehicle")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m, down)")
        ax.invert_zaxis()
        ax.legend(loc="upper left", fontsize=7)
        err = eta - ref
        err[:, 3:] = ssa(err[:, 3:])
        for i, name in enumerate(DOF_NAMES):
            ae.plot(t, err[:, i], lw=1, label=name)
        ae.set_xlabel("t (s)")
        ae.set_ylabel("error (m, rad)")
        ae.legend(fontsize=7, ncol=2)
        ae.grid(alpha=0.3)
        self.fig.tight_layout()
        self.fig.canvas.draw()
        frame = np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()
        if self.interactive:
            self.plt.pause(0.001)
        return frame

    def close(self) -> None:
        self.plt.close(self.fig)
