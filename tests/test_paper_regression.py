"""The paper scenarios, ``field`` and the ocean tiers with navigation are bit-identical to a pinned rollout
(models beyond them are off in the paper scenarios and ``field``; the ocean pins guard refactors of the compiled
fluid, sensor and filter stages).

Each case runs a short rollout with fixed actions and hashes every observation, reward and info array
of it (SHA-256 of the raw float64 bytes). The pinned digests were computed on this machine's build
(numpy, numba, libm): a digest change means a changed result, e.g. an ocean or navigation model that
leaks into a scenario that must not have it, or a kernel refactor that is not bit-identical.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from rov_gym import ROVTrackEnv, ROVTrackVectorEnv

PINNED = {
    "paper-example-1": "b50f82ea04939b45b54c427ae8646e7b4da64f47a8db0be49abfdcc6ea7dfaa2",
    "paper-example-2": "e336d851a4f6bc38723d2d43a121bd3ca04c92ff9b038e36d170e4d3f9794ebf",
    "field": "274d1d1363cc7c61fe1c532f86b2bf9a420f25c7b24dcf9ba82531bdb4b0cd43",
    "field-vector": "fa815e619cda80b540cf9dd90ea6e11ae7fbc9afddbbdc95a7a98864a660bcf3",
    "ocean-fault-vector": "cf70262fce17599575acfc821346d405336740bb25861eadc856bbcec44896db",
    "ocean-nav": "208b5ff706d3c20733136f7cc3a5ff22337e16681e70f969b9ea04d878efe5e5",
}


def _actions(n_steps: int, n_envs: int) -> np.ndarray:
    return np.random.default_rng(1234).uniform(-0.6, 0.6, (n_steps, n_envs, 6))


def rollout_digest(case: str, n_steps: int = 300) -> str:
    """SHA-256 of a short rollout's observations, rewards and info arrays."""
    h = hashlib.sha256()
    if case.endswith("-vector"):
        env = ROVTrackVectorEnv(6, case.removesuffix("-vector"))
        obs, info = env.reset(seed=11)
        h.update(obs.tobytes())
        for a in _actions(n_steps, 6):
            obs, rew, term, trunc, info = env.step(a)
            for arr in (obs, rew, term, info["eta"], info["nu"], info["tau_applied"], info["tau_request"]):
                h.update(np.ascontiguousarray(arr).tobytes())
        return h.hexdigest()
    env = ROVTrackEnv(case)
    obs, info = env.reset(seed=11)
    h.update(obs.tobytes())
    for a in _actions(n_steps, 1)[:, 0]:
        obs, rew, term, trunc, info = env.step(a)
        h.update(obs.tobytes())
        h.update(np.float64(rew).tobytes())
        for key in ("eta", "nu", "tau_applied", "tau_request"):
            h.update(np.ascontiguousarray(info[key]).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("case", sorted(PINNED))
def test_rollout_is_bit_identical(case):
    assert rollout_digest(case) == PINNED[case]
