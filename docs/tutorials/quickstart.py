# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Tutorial: the environment, M4, a residual policy and an evaluation
#
# This tutorial is a [jupytext](https://jupytext.readthedocs.io) notebook kept as a Python script
# (`docs/tutorials/quickstart.py`): run it with `python docs/tutorials/quickstart.py`, or open it as a
# notebook with `jupytext --to notebook docs/tutorials/quickstart.py`. `tests/test_tutorial.py` runs it.
#
# ## 1. The environment
#
# Importing `rov_gym` registers `ROVTrack-v0`. A scenario names the vehicle, actuator, reference,
# timing and disturbances; `paper-example-2` is the paper's helix with von Benzon's thrusters. The
# episodes here are shortened to 3 s with the `duration` override so that the tutorial runs in seconds.

# %%
import gymnasium as gym
import numpy as np

import rov_gym  # registers ROVTrack-v0

env = gym.make("ROVTrack-v0", scenario="paper-example-2", duration=3.0)
obs, info = env.reset(seed=0)
print(env.observation_space, env.action_space)
print({name: part.round(3).tolist() for name, part in rov_gym.split_observation(obs).items() if name != "t"})

# %% [markdown]
# The observation holds the measured pose and velocity, the reference and its two derivatives, and the
# time; the action is a normalised body wrench in `[-1, 1]^6`, scaled by `env.unwrapped.action_scale`.
#
# ## 2. The paper's controller M4
#
# `agents.make_policy` builds a controller configured from the environment (vehicle, control period,
# predefined time `Tc`, action scale). Its `predict` has Stable-Baselines3's signature; `episode_start`
# resets M4's adaptive fuzzy weights.


# %%
from agents import make_policy


def rollout(policy, env, seed: int) -> float:
    """One episode; returns the position RMSE (m) over the last second."""
    obs, info = env.reset(seed=seed)
    errors, times = [], []
    terminated = truncated = False
    step = 0
    while not (terminated or truncated):
        action, _ = policy.predict(obs, episode_start=np.array([step == 0]))
        obs, reward, terminated, truncated, info = env.step(action)
        parts = rov_gym.split_observation(obs)
        errors.append(parts["eta"][:3] - parts["eta_d"][:3])
        times.append(parts["t"])
        step += 1
    errors, times = np.array(errors), np.array(times)
    last = times >= times[-1] - 1.0
    return float(np.sqrt(np.mean(np.sum(errors[last] ** 2, axis=1))))


m4 = make_policy("M4", env)
rmse_m4 = rollout(m4, env, seed=0)
print(f"M4: position RMSE over the last second {rmse_m4:.4f} m")
assert np.isfinite(rmse_m4) and rmse_m4 < 0.5

# %% [markdown]
# ## 3. A residual policy on top of M4
#
# `M4+residual` is a shipped learned policy: a small actor (NumPy only) adds a correction to M4's
# command on the `field` scenario (T200 thrusters, randomised plant, current, sensor noise). It is
# built by name like the controllers: `make_policy` knows every name that `python -m evaluate list`
# prints (`PPO` and `SAC` are the shipped policies trained from scratch).

# %%
field = gym.make("ROVTrack-v0", scenario="field", duration=3.0)
residual = make_policy("M4+residual", field)
print(type(residual).__name__, "on", type(residual.base).__name__)
rmse_residual = rollout(residual, field, seed=300000)
rmse_base = rollout(make_policy("M4", field), field, seed=300000)
print(f"field, seed 300000: M4 {rmse_base:.4f} m, M4+residual {rmse_residual:.4f} m")

# %% [markdown]
# ## 4. An evaluation
#
# `evaluate.run` runs one policy over seeds, batched through the native vector environment (one
# environment per seed), and measures every metric of the Model page on identical episodes for every
# policy. `RunResult.windowed` returns a per-episode metric in a window (`"whole"`, `"tc"` for t ≥ Tc,
# `"ss"` for t ≥ t_ss).

# %%
from evaluate import RunSpec, run

seeds = [300000, 300001, 300002]
results = {name: run(RunSpec("field", name, seeds=seeds, overrides={"duration": 6.0}))
           for name in ("M4", "M4+residual")}
for name, result in results.items():
    rmse = result.windowed("rmse_position", "tc")
    print(f"{name:12s} position RMSE, t >= Tc: {rmse.mean():.4f} m over {len(rmse)} episodes")
    assert rmse.shape == (len(seeds),) and np.all(np.isfinite(rmse))

# %% [markdown]
# The same from the command line, with tables, figures and a report in the output directory:
#
# ```sh
# python -m evaluate run --scenario field --set duration=6 --policies M4 M4+residual \
#     --seeds 300000-300002 --out results/tutorial
# ```
