"""The paper scenarios, ``field`` and the ocean tiers with navigation match a stored rollout to 1e-9
(models beyond them are off in the paper scenarios and ``field``; the ocean pins guard refactors of the compiled
fluid, sensor and filter stages).

Each case runs a short rollout with fixed actions and records its observations, rewards and info arrays; every
tenth step of them and their sums over all steps are compared with ``tests/data/rollout_reference.npz``. The
tolerance, not bit equality, is what holds across machines: the last bits differ by CPU (an AMD EPYC gave other
SHA-256 digests for ``ocean-nav`` and ``ocean-fault`` than the machine that first pinned them). One measured
source: the thruster allocation's pseudo-inverse and the batched matrix products go through the BLAS that numpy
loads, and with ``OPENBLAS_CORETYPE`` set to another kernel the rollouts move by up to 8e-13 in absolute value
(5e-11 relative). A model change moves them by orders of magnitude more (tested).

    python tests/test_paper_regression.py   # rewrites the reference after a deliberate model change
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rov_gym import ROVTrackEnv, ROVTrackVectorEnv

REFERENCE = Path(__file__).parent / "data" / "rollout_reference.npz"
CASES = ("paper-example-1", "paper-example-2", "field", "field-vector", "ocean-fault-vector", "ocean-nav")
KEYS = ("obs", "reward", "eta", "nu", "tau_applied", "tau_request")
#: |x - reference| <= ATOL + RTOL |reference|: 1000 x the largest cross-kernel difference measured.
RTOL = ATOL = 1e-9


#: The paper scenarios' ideal actuator maps the action's bounds to ~1e5 N: their actions are scaled so that the
#: vehicle moves without diverging (at full scale every episode ends on its first step).
ACTION_SCALE = {"paper-example-1": 1e-3, "paper-example-2": 1e-3}


def _actions(n_steps: int, n_envs: int, scale: float = 1.0) -> np.ndarray:
    return scale * np.random.default_rng(1234).uniform(-0.6, 0.6, (n_steps, n_envs, 6))


def rollout_record(case: str, n_steps: int = 300) -> dict[str, np.ndarray]:
    """A short rollout's observations, rewards and info arrays, stacked over its steps."""
    if case.endswith("-vector"):
        env = ROVTrackVectorEnv(6, case.removesuffix("-vector"))
        actions = _actions(n_steps, 6)
    else:
        env = ROVTrackEnv(case)
        actions = _actions(n_steps, 1, ACTION_SCALE.get(case, 1.0))[:, 0]
    obs, _ = env.reset(seed=11)
    rows: dict[str, list[np.ndarray]] = {key: [] for key in KEYS}
    first_obs = np.array(obs, dtype=float)
    for a in actions:
        obs, reward, terminated, _, info = env.step(a)
        assert not np.any(terminated), f"{case}: the regression rollout must not end"
        rows["obs"].append(np.array(obs, dtype=float))
        rows["reward"].append(np.array(reward, dtype=float))
        for key in KEYS[2:]:
            rows[key].append(np.array(info[key], dtype=float))
    return {"obs0": first_obs, **{key: np.stack(v) for key, v in rows.items()}}


def fingerprint(record: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The first observation, every tenth step of each array and its sum over all steps."""
    out = {"obs0": record["obs0"]}
    for key in KEYS:
        out[key] = record[key][::10]
        out[key + "_sum"] = record[key].sum(axis=0)
    return out


@pytest.mark.parametrize("case", CASES)
def test_rollout_matches_the_stored_reference(case):
    reference = np.load(REFERENCE)
    for key, value in fingerprint(rollout_record(case)).items():
        np.testing.assert_allclose(value, reference[f"{case}/{key}"], rtol=RTOL, atol=ATOL, err_msg=f"{case}/{key}")


def test_the_tolerance_sees_a_change_of_the_model():
    """A water current of 1 µm/s more moves the rollout far outside the tolerance."""
    from rov_gym import get_scenario

    base = rollout_record("field", n_steps=100)
    scenario = get_scenario("field")
    changed = ROVTrackEnv(scenario.replace(current_ned=tuple(np.add(scenario.current_ned, (1e-6, 0.0, 0.0)))))
    changed.reset(seed=11)
    eta = np.stack([np.array(changed.step(a)[4]["eta"], dtype=float) for a in _actions(100, 1)[:, 0]])
    assert not np.allclose(eta, base["eta"], rtol=RTOL, atol=ATOL)
    assert np.allclose(eta, base["eta"], rtol=1e-3, atol=1e-3)  # the same rollout otherwise


if __name__ == "__main__":
    REFERENCE.parent.mkdir(exist_ok=True)
    np.savez_compressed(REFERENCE, **{f"{case}/{key}": value for case in CASES
                                      for key, value in fingerprint(rollout_record(case)).items()})
    print(f"wrote {REFERENCE}")
