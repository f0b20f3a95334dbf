"""Stable-Baselines3 adapter: the native vector env as an SB3 ``VecEnv``.

SB3's ``VecEnv`` differs from Gymnasium's ``VectorEnv``: it auto-resets in the same step,
puts the last observation of a finished episode in ``info["terminal_observation"]`` and
``info["TimeLimit.truncated"]``, takes seeds through :meth:`seed` and reset options through
:meth:`set_options`, and returns a list of per-environment info dicts. This module needs
``stable-baselines3`` (the ``rl`` extra); :mod:`rov_gym` itself does not.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from rov_gym.vecenv_common import SharedSimulatorVecEnvMethods
from rov_gym.vector_env import ROVTrackVectorEnv

#: Per-step info keys copied into each environment's info dict (cheap scalars and small arrays).
SB3_INFO_KEYS = ("t", "tau_applied", "saturated", "diverged")


class ROVTrackVecEnv(SharedSimulatorVecEnvMethods, VecEnv):
    """``ROVTrackVectorEnv`` behind SB3's ``VecEnv`` interface.

    Args:
        num_envs: Number of environments, or an existing :class:`ROVTrackVectorEnv` to wrap
            (it is switched to same-step autoreset).
        **kwargs: Passed to :class:`ROVTrackVectorEnv` (``scenario=...`` and overrides).
    """

    def __init__(self, num_envs: int | ROVTrackVectorEnv = 1, **kwargs: Any) -> None:
        if isinstance(num_envs, ROVTrackVectorEnv):
            if kwargs:
                raise ValueError("pass either an existing ROVTrackVectorEnv or construction kwargs, not both")
            venv = num_envs
        else:
            venv = ROVTrackVectorEnv(num_envs, autoreset_mode="same_step", **kwargs)
        from gymnasium.vector.vector_env import AutoresetMode

        venv.autoreset_mode = AutoresetMode.SAME_STEP
        venv.metadata = {**venv.metadata, "autoreset_mode": AutoresetMode.SAME_STEP}
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None

    # Attributes controllers read (vehicle, dt, tc, action_scale, scenario...) pass through.
    def __getattr__(self, name: str) -> Any:
        if name.startswith("_") or name == "venv":
            raise AttributeError(name)
        return getattr(self.venv, name)

    def reset(self) -> np.ndarray:
        seeds = [s for s in self._seeds] if any(s is not None for s in self._seeds) else None
        options = self._options[0] if self._options and self._options[0] else None
        obs, _ = self.venv.reset(seed=seeds, options=options)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        done = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(done):
            final = info["final_info"]
            d = infos[i]
            for k in SB3_INFO_KEYS:
                d[k] = final[k][i]
            d["terminal_observation"] = info["final_obs"][i]
            d["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]
