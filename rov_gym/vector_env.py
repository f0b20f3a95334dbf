"""Native batched ``ROVTrack-v0``: N vehicles advanced by one compiled call per step.

Reached by ``gym.make_vec("ROVTrack-v0", num_envs=N, vectorization_mode="vector_entry_point")``
or directly as :class:`ROVTrackVectorEnv`. It is exactly N :class:`~rov_gym.env.ROVTrackEnv`
(same simulator code): environment ``i`` reset with seed ``seed + i`` gives the episode a
single env gives with that seed (tested to 1e-9).

Autoreset follows Gymnasium 1.x and is declared in ``metadata["autoreset_mode"]``:

* ``NEXT_STEP`` (default): the step after an episode ends resets that environment,
  ignores its action and returns its first observation with reward 0.
* ``SAME_STEP``: a finished environment is reset in the same step; its last observation
  and info are in ``info["final_obs"]`` / ``info["final_info"]`` (with ``_final_obs`` masks).
* ``DISABLED``: nothing resets by itself; call ``reset(options={"reset_mask": mask})``.

``info`` holds the per-step data of :class:`~rov_gym.env.ROVTrackEnv` as arrays with a leading
``num_envs`` axis (and Gymnasium's ``_key`` masks).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import VectorEnv
from gymnasium.vector.utils import batch_space
from gymnasium.vector.vector_env import AutoresetMode

from rov_gym import validation
from rov_gym._ocean_kernels import flag_columns_parallel, flag_columns_serial
from rov_gym.env import (
    RESET_OPTIONS,
    ScenarioAttributes,
    action_space,
    build_simulator,
    check_reset_options,
    observation_space,
)
from rov_gym.kernel_dispatch import SerialOrThreaded
from rov_gym.ocean_sim import BOOL_INFO_KEYS
from rov_gym.params import VehicleParams
from rov_gym.scenarios import Scenario
from rov_gym.trajectories import Trajectory

INFO_KEYS = ("t", "eta", "nu", "eta_d", "tau_request", "tau_applied", "saturated", "diverged", "pitch_singular")


def as_autoreset_mode(mode: AutoresetMode | str) -> AutoresetMode:
    """``AutoresetMode`` from the enum, its value (``"SameStep"``) or a snake-case name (``"same_step"``)."""
    if isinstance(mode, AutoresetMode):
        return mode
    key = str(mode).replace("_", "").replace("-", "").lower()
    for m in AutoresetMode:
        if key in (m.name.replace("_", "").lower(), m.value.lower()):
            return m
    raise ValueError(f"autoreset_mode must be one of {[m.name.lower() for m in AutoresetMode]}, got {mode!r}")


class ROVTrackVectorEnv(ScenarioAttributes, VectorEnv):
    """N BlueROV2s on one scenario, stepped together.

    Args:
        num_envs: Number of environments N.
        scenario, trajectory, vehicle, **overrides: As :class:`~rov_gym.env.ROVTrackEnv`.
        autoreset_mode: ``"next_step"`` (default), ``"same_step"`` or ``"disabled"``.
        render_mode: Only ``None`` (render single environments instead).
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, scenario: str | Scenario = "paper-example-2", *,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP, render_mode: str | None = None,
                 trajectory: Trajectory | None = None, vehicle: str | VehicleParams | None = None,
                 **overrides: Any) -> None:
        if render_mode is not None:
            raise ValueError("ROVTrackVectorEnv does not render; render_mode must be None "
                             "(use ROVTrackEnv(render_mode=...) for frames)")
        self.sim = build_simulator(scenario, num_envs, trajectory, vehicle, overrides)
        self.num_envs = self.sim.n
        self.autoreset_mode = as_autoreset_mode(autoreset_mode)
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        self.render_mode = None
        self.single_observation_space = observation_space()
        self.single_action_space = action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs: list[np.random.Generator] | None = None
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)
        self._all_present = np.ones(self.num_envs, dtype=bool)  # the infos' "_key" masks (read-only, shared)
        self._all_present.setflags(write=False)
        # the bool infos: their columns of the info block, and each key's part of the bool block made of them
        self._flag_cols, self._flag_parts = _flag_layout(self.sim.info_slices)
        self._flag_kernel = SerialOrThreaded(flag_columns_serial, flag_columns_parallel)

    # ------------------------------------------------------------------ reset
    def _seed(self, seed: int | Sequence[int | None] | None) -> None:
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        else:
            seeds = self._seed_list(seed)
        if self._rngs is None or seed is not None:
            self._rngs = [seeding.np_random(s)[0] for s in seeds]

    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all environments, or those of ``options["reset_mask"]``.

        ``seed``: an int (environment ``i`` gets ``seed + i``) or one seed per environment.
        ``options``: ``eta0`` / ``nu0`` (6 values, or ``(N, 6)``) and ``reset_mask`` (bool ``(N,)``).
        """
        options = check_reset_options(options, (*RESET_OPTIONS, "reset_mask"))
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(self.num_envs, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ValueError(f"reset_mask must be a bool array of shape ({self.num_envs},), "
                                 f"got {mask.dtype} {mask.shape}")
        if seed is not None and not mask.all():
            # Re-seed only the masked environments.
            self._seed_masked(seed, mask)
        else:
            self._seed(seed)
        idx = np.flatnonzero(mask)
        self.sim.reset_envs(idx, self._rngs, eta0=options.get("eta0"), nu0=options.get("nu0"))
        self._needs_reset[idx] = False
        self.sim.diverged[idx] = False
        self.sim.pitch_singular[idx] = False
        self.sim.last_reward[idx] = 0.0
        self.sim.set_observations(idx)
        infos = self._infos()
        return self.sim.last_obs, infos

    def _seed_list(self, seed: int | Sequence[int | None]) -> list[int | None]:
        """One seed per environment: ``seed + i`` for an int, else the sequence (checked: ``None`` or ints >= 0)."""
        n = self.num_envs
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
            return [validation.seed(seed) + i for i in range(n)]
        if isinstance(seed, (str, bytes)) or not isinstance(seed, Sequence | np.ndarray):
            raise TypeError(f"seed must be an int or a sequence of {n} seeds, got {validation.describe(seed)}")
        seeds = [validation.seed(s, f"seed[{i}]") for i, s in enumerate(seed)]
        if len(seeds) != n:
            raise ValueError(f"seed must be an int or a sequence of {n} seeds, got {len(seeds)} seeds")
        return seeds

    def _seed_masked(self, seed: int | Sequence[int | None], mask: np.ndarray) -> None:
        if self._rngs is None:
            self._seed(None)
        seeds = self._seed_list(seed)
        for i in np.flatnonzero(mask):
            self._rngs[i] = seeding.np_random(seeds[i])[0]

    # ------------------------------------------------------------------ step
    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if self._rngs is None:
            raise RuntimeError("call reset() before step()")
        sim = self.sim
        actions = validation.real_array(actions, "actions", (self.num_envs, 6))
        restart = self._needs_reset
        if self.autoreset_mode == AutoresetMode.NEXT_STEP and restart.any():
            # Environments that finished last step are reset instead of stepped.
            sim.advance(actions, self._rngs, active=~restart)
        else:
            sim.advance(actions, self._rngs)
        _, terminated, _, truncated = sim.flags_copy()
        reward = sim.last_reward.copy()
        done = terminated | truncated
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            if restart.any():
                idx = np.flatnonzero(restart)
                sim.reset_envs(idx, self._rngs)
                sim.set_observations(idx)
                reward[idx] = 0.0
                terminated[idx] = truncated[idx] = False
                sim.diverged[idx] = sim.pitch_singular[idx] = False
                done[idx] = False
            infos = self._infos()
            self._needs_reset = done
            return sim.last_obs, reward, terminated, truncated, infos
        infos = self._infos()
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            idx = np.flatnonzero(done)
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in idx:
                final_obs[i] = sim.last_obs[i].copy()
            infos["final_obs"] = final_obs
            infos["_final_obs"] = done.copy()
            infos["final_info"] = {k: v for k, v in infos.items() if not k.startswith(("final", "_final"))}
            infos["_final_info"] = done.copy()
            sim.reset_envs(idx, self._rngs)
            sim.set_observations(idx)
            infos = {**self._infos(), "final_obs": infos["final_obs"], "_final_obs": infos["_final_obs"],
                     "final_info": infos["final_info"], "_final_info": infos["_final_info"]}
        elif self.autoreset_mode == AutoresetMode.DISABLED:
            self._needs_reset = done
        return sim.last_obs, reward, terminated, truncated, infos

    def _infos(self) -> dict[str, Any]:
        sim = self.sim
        ones = self._all_present
        # Handed out as views (the observation too): fresh every step, never written again by the simulator.
        block = sim.hand_out_outputs()[1]
        saturated, diverged, pitch, _ = sim.flags_copy()
        infos: dict[str, Any] = {"t": sim.step_count * sim.dt, "_t": ones}
        flags = np.empty((self.num_envs, len(self._flag_cols)), dtype=bool)
        if len(self._flag_cols):
            self._flag_kernel.kernel_for(self.num_envs)(block, self._flag_cols, flags)
        for key, part in sim.info_slices.items():
            infos[key] = flags[:, self._flag_parts[key]] if key in self._flag_parts else block[:, part]
            infos["_" + key] = ones
        infos.update(saturated=saturated, _saturated=ones, diverged=diverged, _diverged=ones,
                     pitch_singular=pitch, _pitch_singular=ones)
        return infos

    def close_extras(self, **kwargs: Any) -> None:
        pass


def _flag_layout(info_slices: dict[str, slice | int]) -> tuple[np.ndarray, dict[str, slice | int]]:
    """The info-block columns of the keys of :data:`~rov_gym.ocean_sim.BOOL_INFO_KEYS`, in order, and each such
    key's column (scalar info) or columns of the bool block built from them."""
    cols: list[int] = []
    parts: dict[str, slice | int] = {}
    for key, part in info_slices.items():
        if key not in BOOL_INFO_KEYS:
            continue
        if isinstance(part, slice):
            parts[key] = slice(len(cols), len(cols) + part.stop - part.start)
            cols.extend(range(part.start, part.stop))
        else:
            parts[key] = len(cols)
            cols.append(part)
    return np.array(cols, dtype=np.int64), parts
