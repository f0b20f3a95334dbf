"""Bad input at the boundary (issue 11): every bad value gets a named error, every good one finite outputs.

Property-based tests (hypothesis, bounded and derandomised so that CI is reproducible) feed random
configurations, actions, reset options and observations; each must either raise a ``ValueError`` /
``TypeError`` whose message names the parameter, or give finite observations, rewards and actions.
Then one regression test per category of the issue.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from datetime import timedelta
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from agents import POLICIES, make_policy
from agents.base import MAX_ABS_OBSERVATION
from evaluate import cli as evaluate_cli
from evaluate.cli_common import OutputExistsError, results_directory
from evaluate.studies import robustness
from rov_gym import OBS_DIM, RewardConfig, ROVTrackEnv, ROVTrackVectorEnv, get_scenario
from rov_gym.scenarios import Randomization
from rov_gym.validation import MAX_EPISODE_STEPS

#: Hypothesis settings of every property here: a fixed example budget, reproducible examples, a generous
#: per-example deadline (a loaded 2-core CI machine), no example database in the source tree.
BOUNDED = settings(max_examples=150, deadline=timedelta(seconds=5), derandomize=True, database=None,
                   suppress_health_check=[HealthCheck.too_slow])
#: A short, fast episode (50 control steps).
FAST = {"scenario": "paper-example-1", "duration": 0.05}
REWARD_KEYS = [f.name for f in dataclasses.fields(RewardConfig)]
RANDOMIZATION_KEYS = [f.name for f in dataclasses.fields(Randomization)]

_ENV = ROVTrackEnv("field")
_OBS0, _ = _ENV.reset(seed=0)
# Compile (or load) the simulator and controller kernels here, not inside a deadline-bounded example.
_ENV.step(np.zeros(6))
for _name in POLICIES:
    make_policy(_name, _ENV).predict(_OBS0)

floats_any = st.floats(allow_nan=True, allow_infinity=True)
#: Values of every kind a user might type where a number is expected.
anything = st.one_of(
    floats_any, st.floats(-10, 10), st.integers(-10**6, 10**6), st.booleans(), st.none(), st.text(max_size=4),
    st.complex_numbers(max_magnitude=10), st.lists(st.floats(-10, 10), max_size=7),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


def mostly(good: st.SearchStrategy) -> st.SearchStrategy:
    """Half the draws from ``good`` (plausible values, so that the finite-output branch is exercised), half bad."""
    return st.booleans().flatmap(lambda ok: good if ok else anything)


def some_fields(fields: dict[str, st.SearchStrategy], extra: str, max_size: int = 3) -> st.SearchStrategy:
    """Dicts of up to ``max_size`` of ``fields`` (each value :func:`mostly` plausible) or the unknown key ``extra``."""
    keys = st.lists(st.sampled_from([*fields, extra]), unique=True, max_size=max_size)
    return keys.flatmap(lambda ks: st.fixed_dictionaries({k: mostly(fields.get(k, st.floats(0, 1))) for k in ks}))


def outcome(call: Any, *names: str) -> tuple[Exception | None, Any]:
    """``(None, call())``, or ``(exc, None)`` for a ValueError/TypeError, whose message must name one of ``names``."""
    try:
        result = call()
    except (ValueError, TypeError) as exc:
        message = str(exc)
        assert any(n in message for n in names), f"{type(exc).__name__} does not name {names}: {message}"
        event(f"refused with a named {type(exc).__name__}")  # the split shows with --hypothesis-show-statistics
        return exc, None
    event("accepted: outputs checked finite")
    return None, result


def run_episode(env: ROVTrackEnv, actions: np.ndarray, options: dict | None = None) -> None:
    """Reset and step ``env``; every observation, reward and info value must be finite, rewards <= 0."""
    obs, info = env.reset(seed=0, options=options)
    assert np.isfinite(obs).all()
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        assert np.isfinite(obs).all() and math.isfinite(reward) and reward <= 0.0
        assert terminated == info["diverged"]
        assert all(np.isfinite(np.asarray(v, dtype=float)).all() for v in info.values())
        if terminated or truncated:
            break


# ------------------------------------------------------------------ properties
@BOUNDED
@given(config=some_fields({k: st.floats(0, 1e3) for k in REWARD_KEYS}, "w_pos"),
       start=st.sampled_from([None, 1e200, -1e100, 60.0]))
def test_random_reward_configs_raise_named_errors_or_give_finite_rewards(config: dict, start: float | None) -> None:
    """Any reward dict: a named error at construction, or finite rewards <= 0 even from an extreme start."""
    exc, env = outcome(lambda: ROVTrackEnv(**FAST, reward=config), "reward")
    if exc is None:
        options = None if start is None else {"eta0": [start, 0, 0, 0, 0, 0]}
        run_episode(env, np.ones((5, 6)), options)


@BOUNDED
@given(config=some_fields({k: st.floats(0, 0.9) for k in RANDOMIZATION_KEYS}, "noise"))
def test_random_randomization_configs_raise_named_errors_at_construction_or_give_finite_observations(
        config: dict) -> None:
    exc, env = outcome(lambda: ROVTrackEnv("field", duration=0.1, randomization=config), "randomization")
    if exc is None:
        run_episode(env, np.zeros((10, 6)))
        # the keys given changed, the others kept field's values
        rnd = env.scenario.randomization
        field_rnd = get_scenario("field").randomization
        for key in RANDOMIZATION_KEYS:
            expected = float(config[key]) if key in config else getattr(field_rnd, key)
            assert getattr(rnd, key) == expected, key


def six(low: float, high: float) -> st.SearchStrategy:
    return st.lists(st.floats(low, high), min_size=6, max_size=6)


#: Plausible values of the scenario fields (and extreme ones: 1e-12 s steps, 1e250 m starts).
SCENARIO_FIELDS = {
    "dt": st.one_of(st.floats(1e-4, 0.05), st.floats(1e-12, 1e12)), "duration": st.floats(0.01, 0.2),
    "tc": st.floats(0.1, 10), "substeps": st.integers(-1, 5), "eta0": st.one_of(six(-5, 5), six(-1e250, 1e250)),
    "nu0": st.one_of(six(-2, 2), six(-1e250, 1e250)), "current_ned": st.lists(st.floats(-1, 1), min_size=3, max_size=3),
    "wrench_limit": st.one_of(st.floats(0, 1e5), six(-10, 1e5)), "max_position_error": st.floats(0, 100),
    "max_speed": st.floats(0, 50), "max_pitch": st.floats(0, 2), "t_ss": st.floats(-1, 10),
}


@BOUNDED
@given(overrides=some_fields(SCENARIO_FIELDS, "ddt"))
def test_random_scenario_overrides_raise_named_errors_or_give_finite_outputs(overrides: dict) -> None:
    overrides = {"duration": 0.05, **overrides}
    exc, env = outcome(lambda: ROVTrackEnv("paper-example-1", **overrides), *overrides, "duration / dt",
                       "unknown scenario field")
    if exc is None:
        assert env.n_steps <= MAX_EPISODE_STEPS
        run_episode(env, np.full((3, 6), 0.5))


actions = st.one_of(
    st.lists(floats_any, min_size=6, max_size=6), st.lists(st.floats(-1e300, 1e300), min_size=0, max_size=8),
    st.lists(st.complex_numbers(max_magnitude=2), min_size=6, max_size=6), st.text(max_size=6),
    st.dictionaries(st.text(max_size=2), st.floats(), max_size=2), st.none(), floats_any,
    st.lists(st.text(max_size=2), min_size=6, max_size=6), st.lists(st.booleans(), min_size=6, max_size=6),
)


@BOUNDED
@given(action=actions)
def test_random_actions_raise_named_errors_or_give_finite_steps(action: Any) -> None:
    env = ROVTrackEnv(**FAST)
    env.reset(seed=0)
    exc, result = outcome(lambda: env.step(action), "action")
    if exc is None:
        obs, reward, terminated, _, info = result
        assert np.isfinite(obs).all() and math.isfinite(reward) and terminated == info["diverged"]
    venv = ROVTrackVectorEnv(2, **FAST)
    venv.reset(seed=0)
    batch = action if not isinstance(action, list) else [action, action]
    exc, result = outcome(lambda: venv.step(batch), "action")
    if exc is None:
        obs, reward, terminated, _, info = result
        assert np.isfinite(obs).all() and np.isfinite(reward).all()
        np.testing.assert_array_equal(terminated, info["diverged"])


state_values = st.one_of(
    st.lists(st.floats(-1e250, 1e250), min_size=6, max_size=6), st.lists(floats_any, min_size=6, max_size=6),
    st.lists(st.floats(-10, 10), max_size=7), st.text(max_size=3), st.none(),
    st.lists(st.complex_numbers(max_magnitude=2), min_size=6, max_size=6),
)


@BOUNDED
@given(options=st.one_of(
    st.none(), st.lists(st.integers(), max_size=3), st.text(max_size=3),
    st.dictionaries(st.sampled_from(["eta0", "nu0", "eta"]), state_values, max_size=2)),
    seed=st.one_of(st.none(), st.integers(-5, 2**40), st.text(max_size=2), st.floats(-2, 2)))
def test_random_reset_options_and_seeds_raise_named_errors_or_give_finite_episodes(options: Any, seed: Any) -> None:
    env = ROVTrackEnv(**FAST)
    exc, _ = outcome(lambda: env.reset(seed=seed, options=options), "options", "eta0", "nu0", "seed")
    if exc is None:
        obs, reward, terminated, _, info = env.step(np.ones(6))
        assert np.isfinite(obs).all() and math.isfinite(reward) and terminated == info["diverged"]


observation_entries = st.one_of(st.floats(-MAX_ABS_OBSERVATION, MAX_ABS_OBSERVATION), st.floats(-10, 10), floats_any)


@BOUNDED
@given(name=st.sampled_from(sorted(POLICIES)),
       changes=st.lists(st.tuples(st.integers(0, 2 * OBS_DIM - 1), observation_entries), min_size=1, max_size=8),
       steps=st.integers(1, 3))
def test_random_observations_raise_named_errors_or_give_finite_actions(name: str, changes: list, steps: int) -> None:
    """Two environments' observations with random entries: an error naming a slice, or finite actions in [-1, 1];
    M4's weights stay finite (and unchanged by a refused call)."""
    policy = make_policy(name, _ENV)
    obs = np.repeat(_OBS0[None], 2, axis=0)
    policy.predict(obs, episode_start=np.ones(2, bool))
    for index, value in changes:
        obs.flat[index] = value
    weights_before = getattr(policy, "weights", None)
    for _ in range(steps):
        exc, result = outcome(lambda: policy.predict(obs)[0], "eta", "nu", "t [", "observation")
        if exc is not None:
            assert not (np.abs(obs).max() <= MAX_ABS_OBSERVATION)
            if weights_before is not None:
                np.testing.assert_array_equal(policy.weights, weights_before)
            return
        assert np.isfinite(result).all() and np.all(np.abs(result) <= 1.0)
        if weights_before is not None:
            assert np.isfinite(policy.weights).all()


# ------------------------------------------------------------------ one regression test per category
@pytest.mark.parametrize(("reward", "error", "match"), [
    ({"w_position": -1}, ValueError, r"reward\.w_position must be finite and >= 0, got -1"),
    ({"w_attitude": float("nan")}, ValueError, r"reward\.w_attitude must be finite and >= 0, got nan"),
    ({"divergence_penalty": float("nan")}, ValueError, r"reward\.divergence_penalty must be finite"),
    ({"divergence_penalty": -5.0}, ValueError, r"reward\.divergence_penalty must be finite and >= 0"),
    ({"w_pos": 1.0}, ValueError, r"unknown reward key\(s\) \['w_pos'\]; valid keys: \['divergence_penalty', "
                                 r"'w_attitude', 'w_effort', 'w_position'\]"),
    ([1.0, 2.0], TypeError, r"reward must be a RewardConfig or a dict with keys from \['divergence_penalty'"),
    ({"w_effort": "0.1"}, TypeError, r"reward\.w_effort must be a real number, got str '0\.1'"),
    ({"w_position": 1e306}, ValueError, "unbounded"),
])
def test_reward_weights_are_validated(reward: Any, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        ROVTrackEnv(**FAST, reward=reward)


def test_reward_dict_overrides_only_the_keys_given() -> None:
    env = ROVTrackEnv(**FAST, reward={"w_effort": 0.5})
    assert env.scenario.reward == RewardConfig(w_effort=0.5)


@pytest.mark.parametrize(("randomization", "error", "match"), [
    ({"noise_position": float("nan")}, ValueError, r"randomization\.noise_position must be finite and >= 0"),
    ({"damping_rel": float("nan")}, ValueError, r"randomization\.damping_rel must be finite and in \[0, 1\)"),
    ({"damping_rel": -3}, ValueError, r"randomization\.damping_rel must be finite and in \[0, 1\), got -3"),
    ({"mass_rel": 1.0}, ValueError, r"randomization\.mass_rel must be finite and in \[0, 1\)"),
    ({"current_period": 0.0}, ValueError, r"randomization\.current_period must be finite and > 0"),
    ({"weight_minus_buoyancy": 1e4}, ValueError, r"randomization\.weight_minus_buoyancy must be in \[0, "),
    ({"noise": 0.1}, ValueError, r"unknown randomization key\(s\) \['noise'\]; valid keys: \['added_mass_rel'"),
    ("strong", TypeError, r"randomization must be a Randomization or a dict"),
])
def test_randomization_is_validated_at_construction(randomization: Any, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        ROVTrackEnv("field", randomization=randomization)  # construction, not reset


def test_one_noise_key_keeps_the_scenarios_other_noise_and_randomisation() -> None:
    field_rnd = get_scenario("field").randomization
    rnd = ROVTrackEnv("field", randomization={"noise_position": 0.05}).scenario.randomization
    assert rnd == dataclasses.replace(field_rnd, noise_position=0.05)
    assert rnd.noise_angle > 0 and rnd.damping_rel > 0
    # on a scenario without randomisation the dict starts from zeros: only the key given acts
    only = ROVTrackEnv("paper-example-2", randomization={"noise_position": 0.05}).scenario.randomization
    assert only == Randomization(noise_position=0.05)
    assert ROVTrackEnv("field", randomization=None).scenario.randomization is None


@pytest.mark.parametrize(("call", "error", "match"), [
    pytest.param(lambda: ROVTrackEnv(**FAST, dt="0.01"), TypeError, r"dt must be a real number, got str '0\.01'",
                 id="dt-string"),
    pytest.param(lambda: ROVTrackEnv(**FAST, tc=[5.0]), TypeError, r"tc must be a real number, got list", id="tc-list"),
    pytest.param(lambda: ROVTrackEnv(**FAST, substeps=2.5), ValueError, r"substeps must be an integer",
                 id="substeps-fraction"),
    pytest.param(lambda: ROVTrackEnv(**FAST, eta0="origin"), TypeError,
                 r"eta0 must hold real numbers, got str 'origin'", id="eta0-string"),
    pytest.param(lambda: ROVTrackEnv(**FAST, current_ned=(0.1, 0.0)), ValueError,
                 r"current_ned must be 3 values, got shape", id="current-size"),
    pytest.param(lambda: ROVTrackEnv(**FAST, wrench_limit=(1.0, 2.0)), ValueError,
                 r"wrench_limit must be a number or 6 values, got shape \(2,\)", id="wrench_limit-size"),
    pytest.param(lambda: ROVTrackEnv(**FAST, wrench_limit=-1.0), ValueError,
                 r"wrench_limit must be > 0 in every entry", id="wrench_limit-negative"),
    pytest.param(lambda: ROVTrackEnv("paper-example-2", dt=1e-9), ValueError,
                 r"duration / dt gives 7e\+10 control steps per episode, above the limit of 5e\+06; raise dt",
                 id="steps-cap"),
    pytest.param(lambda: ROVTrackVectorEnv("4", **FAST), TypeError, r"num_envs must be an integer, got str '4'",
                 id="num_envs-string"),
    pytest.param(lambda: ROVTrackVectorEnv(10**7, "field"), ValueError, r"num_envs gives .* bytes of simulator state",
                 id="memory-cap"),
    pytest.param(lambda: make_policy("M1", k10="2"), TypeError, r"k10 must hold real numbers, got str '2'",
                 id="gain-string"),
    pytest.param(lambda: make_policy("M4", tcs="7"), TypeError, r"tcs must be a real number, got str '7'",
                 id="tcs-string"),
])
def test_types_and_sizes_are_validated(call: Any, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        call()


@pytest.mark.parametrize(("action", "error", "match", "vector_match"), [
    ("0.5", TypeError, r"action must hold real numbers, got str '0\.5'",
     r"actions must hold real numbers, got str96 values: list \['0\.5', '0\.5'\]"),
    (np.full(6, 0.5 + 1j), TypeError, r"action must hold real numbers, got complex128 values",
     r"actions must hold real numbers, got complex128 values"),
    ({"X": 1.0}, TypeError, r"action must hold real numbers, got dict",
     r"actions must hold real numbers, got an element dict"),
    ([0.1] * 5, ValueError, r"action must have shape \(6,\), got shape \(5,\)",
     r"actions must have shape \(2, 6\), got shape \(2, 5\)"),
    ([0.1, None, 0, 0, 0, 0], TypeError, r"action must hold real numbers, got an element NoneType None",
     r"actions must hold real numbers, got an element NoneType None"),
])
def test_actions_of_the_wrong_type_or_shape_are_refused(action: Any, error: type, match: str,
                                                        vector_match: str) -> None:
    env = ROVTrackEnv(**FAST)
    env.reset(seed=0)
    with pytest.raises(error, match=match):
        env.step(action)
    venv = ROVTrackVectorEnv(2, **FAST)
    venv.reset(seed=0)
    with pytest.raises(error, match=vector_match):
        venv.step(np.stack([action, action]) if isinstance(action, np.ndarray) else [action, action])


@pytest.mark.parametrize(("kwargs", "error", "match"), [
    ({"options": [1, 2, 3]}, TypeError,
     r"reset options must be a dict with keys from \['eta0', 'nu0'(, 'reset_mask')?\], got list \[1, 2, 3\]"),
    ({"options": {"eta0": "abc"}}, TypeError, r"eta0 must hold real numbers, got str 'abc'"),
    ({"options": {"nu0": [1j] * 6}}, TypeError, r"nu0 must hold real numbers, got complex128 values"),
    ({"options": {"eta0": [np.nan] * 6}}, ValueError, r"eta0 must be 6 finite values"),
    ({"seed": -1}, ValueError, r"seed must be None or an integer >= 0, got -1"),
    ({"seed": "1"}, TypeError, r"seed must be (None or an integer >= 0|an int or a sequence of 2 seeds), got str '1'"),
])
def test_reset_options_and_seeds_are_validated(kwargs: dict, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        ROVTrackEnv(**FAST).reset(**kwargs)
    with pytest.raises(error, match=match):
        ROVTrackVectorEnv(2, **FAST).reset(**kwargs)


def test_evaluate_refuses_an_episode_whose_records_exceed_the_allocation_limit() -> None:
    from evaluate.engine.runner import MEMORY_BUDGET, episode_record_bytes

    assert episode_record_bytes(MAX_EPISODE_STEPS) <= MEMORY_BUDGET  # every episode the env allows fits a batch
    with pytest.raises(ValueError, match=r"an episode of 30000000 control steps gives 5\.82e\+09 bytes of full-rate "
                                         r"records, above the limit of 4\.295e\+09"):
        episode_record_bytes(30_000_000)


def test_vector_env_checks_every_seed_of_a_list() -> None:
    with pytest.raises(ValueError, match=r"seed\[1\] must be None or an integer >= 0, got -3"):
        ROVTrackVectorEnv(2, **FAST).reset(seed=[0, -3])


@pytest.mark.parametrize("state", [{"eta0": [1e200, 0, 0, 0, 0, 0]}, {"eta0": [0, -1e300, 0, 0, 0, 1e300]},
                                   {"nu0": [1e200, 0, 0, 0, 0, 1e200]}])
def test_an_extreme_start_ends_as_diverged_with_a_finite_reward(state: dict) -> None:
    env = ROVTrackEnv(**FAST)
    env.reset(seed=0, options=state)
    obs, reward, terminated, truncated, info = env.step(np.zeros(6))
    assert terminated and info["diverged"] and not truncated
    assert math.isfinite(reward) and np.isfinite(obs).all()
    limit = env.scenario.max_position_error
    assert reward >= env.scenario.reward.worst_reward(limit)  # the position error is clipped at the limit


@pytest.mark.parametrize("name", [*sorted(POLICIES), "M4+residual"])
@pytest.mark.parametrize(("index", "value", "slice_name"), [(7, np.nan, r"nu \[6:12\]"), (0, np.inf, r"eta \[0:6\]"),
                                                            (20, -np.inf, r"eta_d_dot \[18:24\]"),
                                                            (14, 1e12, r"eta_d \[12:18\]")])
def test_a_non_finite_measurement_is_refused_naming_its_slice(name: str, index: int, value: float,
                                                              slice_name: str) -> None:
    if name == "M4+residual":
        from agents.residual import load_pretrained

        policy = load_pretrained(_ENV)
    else:
        policy = make_policy(name, _ENV)
    obs = np.repeat(_OBS0[None], 3, axis=0)
    policy.predict(obs, episode_start=np.ones(3, bool))
    base = getattr(policy, "base", policy)
    weights = getattr(base, "weights", None)
    bad = obs.copy()
    bad[1, index] = value
    with pytest.raises(ValueError, match=rf"observation holds .* in {slice_name} of environment row\(s\) \[1\]"):
        policy.predict(bad)
    if weights is not None:  # M4's adaptive state is untouched by the refused call
        np.testing.assert_array_equal(base.weights, weights)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        action = policy.predict(obs)[0]
    assert np.isfinite(action).all()


def test_a_saved_sb3_policy_refuses_a_non_finite_measurement_too() -> None:
    sb3 = pytest.importorskip("stable_baselines3")
    from agents.sb3_policy import SB3Policy

    env = ROVTrackEnv(**FAST)
    policy = SB3Policy(sb3.PPO("MlpPolicy", env, n_steps=16, batch_size=16, device="cpu", seed=0))
    obs, _ = env.reset(seed=0)
    bad = obs.copy()
    bad[30] = np.nan
    with pytest.raises(ValueError, match=r"observation holds non-finite values \(NaN or inf\) in t \[30:31\]"):
        policy.predict(bad)
    assert np.isfinite(policy.predict(obs)[0]).all()


def test_an_unknown_controller_parameter_lists_the_valid_names() -> None:
    with pytest.raises(ValueError, match=r"unknown PredefinedTimeFuzzySMC \(M4\) parameter\(s\) \['bogus'\]; "
                                         r"valid parameters: \['action_scale', 'alpha', .*'gamma', .*'vehicle'"):
        make_policy("M4", _ENV, bogus=1)
    with pytest.raises(ValueError, match=r"valid parameters: .*'k10', 'k11', 'k12'"):
        make_policy("M1", kp=1)


# ------------------------------------------------------------------ command lines
EVALUATE_FAST = ["--scenario", "paper-example-1", "--policies", "M1", "--set", "duration=0.05", "--no-figures",
                 "--no-progress", "--workers", "1"]


@pytest.mark.parametrize(("args", "message"), [
    (["--seeds", "10-5"], "argument --seeds: bad seed range '10-5': the end (5) is below the start (10); write 5-10"),
    (["--seeds", "-3"], "argument --seeds: bad seed '-3': seeds must be integers >= 0"),
    (["--seeds", "x"], "argument --seeds: bad seed 'x': expected an integer >= 0 or a range like 0-9"),
    (["--decimate", "0"], "argument --decimate: must be an integer >= 1, got 0"),
    (["--decimate", "-5"], "argument --decimate: must be an integer >= 1, got -5"),
    (["--band-rel", "nan"], "argument --band-rel: must be finite and >= 0, got nan"),
    (["--t-ss", "-5"], "argument --t-ss: must be finite and >= 0, got -5.0"),
    (["--workers", "0"], "argument --workers: must be an integer >= 1, got 0"),
    (["--policies", "os:getcwd"], "os:getcwd is a builtin_function_or_method, not a policy class"),
    (["--policies", "M4:bogus=1"], "unknown PredefinedTimeFuzzySMC (M4) parameter(s) ['bogus']; valid parameters:"),
    (["--set", "dt=1e-9"], "duration / dt gives 5e+07 control steps per episode, above the limit of 5e+06"),
    (["--set", "reward={'w_position': -1}"], "reward.w_position must be finite and >= 0, got -1"),
])
def test_evaluate_bad_arguments_end_with_one_line_and_status_2(tmp_path: Path, cli_error: Any, args: list[str],
                                                               message: str) -> None:
    status, line = cli_error(evaluate_cli.main, [*EVALUATE_FAST, "--out", str(tmp_path / "out"), *args])
    assert status == 2 and message in line
    assert list(tmp_path.iterdir()) == []  # nothing written, not even an empty or a partial directory


@pytest.mark.parametrize(("args", "message"), [
    (["--cell-episodes", "0"], "argument --cell-episodes: must be an integer >= 1, got 0"),
    (["--field-seeds", "5-1"], "argument --field-seeds: bad seed range '5-1'"),
    (["--speeds", "fast"], "--speeds expects numbers, got 'fast'"),
    (["--band-abs", "inf"], "argument --band-abs: must be finite and >= 0, got inf"),
])
def test_robustness_bad_arguments_end_with_one_line_and_status_2(tmp_path: Path, cli_error: Any, args: list[str],
                                                                 message: str) -> None:
    status, line = cli_error(robustness.main, ["--out", str(tmp_path / "out"), "--no-progress", *args])
    assert status == 2 and message in line
    assert list(tmp_path.iterdir()) == []


def test_a_failed_write_leaves_nothing_behind_and_overwrite_still_works(
        tmp_path: Path, cli_error: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    from evaluate.output import tables

    out = tmp_path / "out"
    argv = [*EVALUATE_FAST, "--out", str(out)]

    def broken(*args: Any, **kwargs: Any) -> None:
        raise ValueError("Out of range float values are not JSON compliant")

    with monkeypatch.context() as m:
        m.setattr(tables, "to_json", broken)
        status, line = cli_error(evaluate_cli.main, argv)
    assert status == 2 and "not JSON compliant" in line
    assert list(tmp_path.iterdir()) == []  # no partial directory: the next run needs no --overwrite
    assert evaluate_cli.main(argv) == 0 and (out / "results.json").is_file()
    stamp = (out / "config.json").read_text()
    with monkeypatch.context() as m:  # a failed --overwrite keeps the old results intact
        m.setattr(tables, "to_json", broken)
        assert cli_error(evaluate_cli.main, [*argv, "--overwrite"])[0] == 2
    assert (out / "config.json").read_text() == stamp and sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert evaluate_cli.main([*argv, "--overwrite"]) == 0 and (out / "config.json").read_text() != stamp


def test_results_directory_moves_into_place_only_when_complete(tmp_path: Path) -> None:
    out = tmp_path / "res"
    with pytest.raises(KeyboardInterrupt), results_directory(out) as tmp:
        (tmp / "half.txt").write_text("x")
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []
    with results_directory(out) as tmp:
        (tmp / "config.json").write_text("{}")
        assert not out.exists()  # not visible before it is complete
    assert (out / "config.json").is_file()
    with pytest.raises(OutputExistsError, match="exists; pass --overwrite"), results_directory(out):
        pass
    with results_directory(out, overwrite=True) as tmp:
        (tmp / "config.json").write_text('{"new": 1}')
    assert (out / "config.json").read_text() == '{"new": 1}' and [p.name for p in tmp_path.iterdir()] == ["res"]
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    with pytest.raises(OutputExistsError, match="holds no config.json"), results_directory(mine, overwrite=True):
        pass
    assert (mine / "notes.txt").read_text() == "keep"


def test_a_config_dataclass_from_a_dict_changes_its_base_and_names_unknown_keys_and_wrong_kinds() -> None:
    from rov_gym.validation import dataclass_from
    from train.residual_env import RewardShaping

    base = RewardConfig(w_effort=0.5)
    changed = dataclass_from(RewardConfig, {"w_position": 2.0}, "reward", base=base)
    assert (changed.w_position, changed.w_effort) == (2.0, 0.5)
    assert dataclass_from(RewardConfig, base, "reward") is base
    assert dataclass_from(RewardConfig, None, "reward", allow_none=True) is None
    with pytest.raises(ValueError, match=r"unknown reward key\(s\) \['w_pos'\]; valid keys: \['divergence_penalty'"):
        dataclass_from(RewardConfig, {"w_pos": 1.0}, "reward")
    with pytest.raises(TypeError, match=r"reward must be a RewardConfig or a dict with keys from"):
        dataclass_from(RewardConfig, None, "reward")
    with pytest.raises(ValueError, match=r"unknown RewardShaping key\(s\) \['env_wieght'\]"):
        RewardShaping.from_dict({"env_wieght": 1.0})
    with pytest.raises(ValueError, match=r"conditions.navigation.dvl.*unknown|unknown conditions.navigation.dvl"):
        get_scenario("ocean-nav").replace(conditions={"navigation": {"dvl": {"rat": 8.0}}})
