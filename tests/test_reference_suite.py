"""The reference suite: analytic derivatives, feasibility, the reference model, batching, tasks and errors."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st

import rov_gym
from rov_gym import ROVTrackEnv, ROVTrackVectorEnv, check_feasible, get_scenario
from rov_gym.references import (
    FAMILIES,
    HELD_OUT_FAMILY,
    HelixFamily,
    HelixRanges,
    LissajousFamily,
    ReferenceFamily,
    StationKeepingFamily,
    StationRanges,
    SurveyFamily,
    WaypointFamily,
    family_samples,
    make_family,
    mixture,
)
from rov_gym.references.station import IMPULSE_PEAK
from rov_gym.suite import BENCHMARK_TASKS, FAMILY_TASKS, MIXED_TASK

CLOSED_FORM = [name for name, cls in FAMILIES.items() if not cls.stateful]
SUITE_TASKS = (*FAMILY_TASKS.values(), MIXED_TASK)


def _params(family: ReferenceFamily, seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.stack([family.draw(rng) for _ in range(n)])


# ---------------------------------------------------------------- analytic derivatives
@settings(max_examples=25, deadline=None, derandomize=True)
@given(name=st.sampled_from(CLOSED_FORM), seed=st.integers(0, 2**31 - 1))
def test_closed_form_derivatives_match_finite_differences(name, seed):
    """Random parameters and times (joins of the piecewise families included): v = dp/dt, a = dv/dt."""
    family = make_family(name)
    params = _params(family, seed, 64)
    t = np.random.default_rng(seed + 1).uniform(0.0, 80.0, 64)
    h = 1e-5
    p, v, a = family.evaluate(params, t)
    pp, vp, _ = family.evaluate(params, t + h)
    pm, vm, _ = family.evaluate(params, t - h)
    np.testing.assert_allclose(v, (pp - pm) / (2 * h), atol=2e-6)
    np.testing.assert_allclose(a, (vp - vm) / (2 * h), atol=2e-5)


@pytest.mark.parametrize("family", [WaypointFamily(), SurveyFamily()])
def test_piecewise_families_are_twice_differentiable_at_every_join(family):
    """At the joins (turn/transit, leg/turn) the velocity and acceleration (yaw included) are continuous."""
    params = _params(family, 3, 8)
    if isinstance(family, WaypointFamily):
        joins = params[:, 1:2 * family.ranges.n_legs]
    else:
        length, spacing, speed = params[:, 0], params[:, 1], params[:, 2]
        t_leg, t_turn = length / speed, 2.1875 * spacing / speed
        joins = np.stack([t_leg, t_leg + t_turn, 2 * t_leg + t_turn, 2 * (t_leg + t_turn)], axis=1)
    eps = 1e-7
    for j in range(joins.shape[1]):
        before = family.evaluate(params, joins[:, j] - eps)
        after = family.evaluate(params, joins[:, j] + eps)
        for b, a in zip(before, after, strict=True):
            np.testing.assert_allclose(b, a, atol=1e-5)


def test_survey_yaw_follows_the_path_and_stays_unwrapped():
    family = SurveyFamily()
    params = _params(family, 5, 16)
    t = np.linspace(0.0, 200.0, 4001)
    for row in params:
        p, v, _ = family.member(row).evaluate(t)
        moving = np.hypot(v[:, 0], v[:, 1]) > 1e-9
        heading = np.arctan2(v[moving, 1], v[moving, 0])
        np.testing.assert_allclose(np.angle(np.exp(1j * (p[moving, 5] - heading))), 0.0, atol=1e-9)
        assert np.abs(np.diff(p[:, 5])).max() < 0.1  # continuous: no 2 pi jumps
        np.testing.assert_allclose(p[:, 2], 0.0)  # constant depth
        assert np.hypot(v[:, 0], v[:, 1]).min() >= 0.89 * row[2]  # never slows to a stop


def test_station_rollout_derivatives_are_consistent():
    family = StationKeepingFamily()
    params = _params(family, 7, 6)
    dt = 0.01
    p, v, a = family.rollout(params, dt, 4000)
    np.testing.assert_allclose((p[2:] - p[:-2]) / (2 * dt), v[1:-1], atol=2e-5)
    np.testing.assert_allclose((v[2:] - v[:-2]) / (2 * dt), a[1:-1], atol=2e-4)


# ---------------------------------------------------------------- the reference model
def test_reference_model_step_response_has_no_overshoot_and_respects_its_limits():
    """One step of every DOF from rest: monotone towards the target, never past it, within V and a_max."""
    family = StationKeepingFamily(n_steps=1)
    r = family.ranges
    rows = [np.concatenate([[omega, r.tau_c[0], r.speed[0], r.angular_speed[0], 1.0],
                            np.full(6, size) * np.array([1, 1, 1, 0.1, 0.1, 0.5])])
            for omega in r.omega for size in (0.05, 0.5, 3.0, -2.0)]
    params = np.array(rows)
    p, v, a = family.rollout(params, 0.01, 6000)
    target = params[:, -6:]
    progress = p / target  # (T, N, 6) from 0 to 1
    assert progress.max() <= 1.0 + 1e-9, "overshoot"
    assert np.diff(progress, axis=0).min() >= -1e-12, "not monotone"
    assert progress[-1].min() > 0.999  # settles
    limits_v = np.array([r.speed[0]] * 3 + [r.angular_speed[0]] * 3)
    limits_a = np.array([r.acceleration] * 3 + [r.angular_acceleration] * 3)
    assert np.all(np.abs(v) <= limits_v * (1 + 1e-9))
    assert np.abs(v).max(axis=0).max() > 0.95 * r.speed[0]  # the large steps reach the speed limit
    omega = params[:, 0, None]
    assert np.all(np.abs(a) <= IMPULSE_PEAK * omega * limits_v * (1 + 1e-6))
    assert np.all(np.abs(a) <= limits_a)


def test_reference_model_limits_hold_for_the_drawn_schedules():
    family = StationKeepingFamily()
    params = _params(family, 11, 64)
    _, v, a = family.rollout(params, 0.01, 4000)
    r = family.ranges
    assert np.abs(v[..., :3]).max() <= r.speed[1] * (1 + 1e-9)
    assert np.abs(v[..., 3:]).max() <= r.angular_speed[1] * (1 + 1e-9)
    assert np.abs(a[..., :3]).max() <= r.acceleration
    assert np.abs(a[..., 3:]).max() <= r.angular_acceleration


def test_reference_model_state_is_part_of_the_episode():
    """The env's reference equals the family's own rollout for the parameters it drew."""
    env = ROVTrackEnv("suite-station", duration=3.0)
    env.reset(seed=4)
    params = env.sim.reference_rows.params[0].copy()
    p, v, a = env.sim.reference_rows.family.rollout(params, env.dt, env.n_steps)
    for k in range(env.n_steps):
        obs, *_ = env.step(np.zeros(6))
        np.testing.assert_array_equal(obs[12:30], np.concatenate([p[k + 1, 0], v[k + 1, 0], a[k + 1, 0]]))


# ---------------------------------------------------------------- feasibility
@pytest.mark.parametrize("task", list(FAMILY_TASKS.values()))
def test_every_reference_drawn_from_the_training_seeds_is_feasible(task):
    sc = get_scenario(task)
    venv = ROVTrackVectorEnv(len(sc.train_seeds), task)
    venv.reset(seed=list(sc.train_seeds))
    rows = venv.sim.reference_rows  # the references the episodes of these seeds follow
    # sampled every 50 ms (the reference model integrated at that step: its peaks differ from the 10 ms
    # episode's by O(h^4), far inside the 1e-3 margin asked here)
    samples = family_samples(rows.family, rows.params, 0.05, int(round(sc.duration / 0.05)))
    report = check_feasible(samples, sc.vehicle, sc.actuator, current_speed=0.375)
    assert report.ok and max(report.ratios.values()) < 1 - 1e-3, report.ratios
    assert max(report.ratios.values()) > 0.2  # the check sees the reference (a zero reference would pass trivially)


def test_feasibility_check_refuses_what_the_thrusters_cannot_give():
    too_fast = HelixFamily(radius=(20.0, 20.0), angular_rate=(0.2, 0.2)).member(HelixFamily(
        radius=(20.0, 20.0), angular_rate=(0.2, 0.2)).draw(np.random.default_rng(0)))
    report = check_feasible(too_fast)
    assert not report.ok and "horizontal speed" in report.violations()[0]
    with pytest.raises(ValueError, match="horizontal speed"):
        report.raise_if_infeasible()
    assert check_feasible(rov_gym.trajectories.Helix()).ok  # the paper's helix
    with pytest.raises(ValueError, match=r"wrench_fraction must be finite and in \(0, 1\], got 1.5"):
        check_feasible(rov_gym.trajectories.Helix(), wrench_fraction=1.5)
    with pytest.raises(TypeError, match="reference must have evaluate"):
        check_feasible(42)


# ---------------------------------------------------------------- batching, determinism, regression
def _rollout(env, actions):
    out = []
    for a in actions:
        obs, r, *_ = env.step(a)
        out.append(np.concatenate([np.ravel(obs), np.ravel(r)]))
    return np.array(out)


@pytest.mark.parametrize("task", SUITE_TASKS)
def test_vector_env_row_is_bit_identical_to_the_single_env(task):
    seeds = [int(s) for s in get_scenario(task).train_seeds[:3]]
    actions = np.random.default_rng(1).uniform(-0.2, 0.2, (60, 3, 6))
    venv = ROVTrackVectorEnv(3, task)
    vobs, _ = venv.reset(seed=seeds)
    vec = np.array([np.concatenate([o.ravel(), r.ravel()]) for o, r in
                    (venv.step(a)[:2] for a in actions)])
    for i in range(3):
        env = ROVTrackEnv(task)
        obs, _ = env.reset(seed=seeds[i])
        np.testing.assert_array_equal(obs, vobs[i])
        single = _rollout(env, actions[:, i])
        np.testing.assert_array_equal(single[:, :31], vec[:, 31 * i:31 * (i + 1)])
        np.testing.assert_array_equal(single[:, 31], vec[:, 93 + i])


@pytest.mark.parametrize("task", ["suite-mixed", "suite-station"])
def test_runs_are_deterministic(task):
    actions = np.random.default_rng(2).uniform(-0.2, 0.2, (40, 4, 6))
    runs = []
    for _ in range(2):
        venv = ROVTrackVectorEnv(4, task)
        venv.reset(seed=5)
        runs.append(_rollout(venv, actions))
    np.testing.assert_array_equal(runs[0], runs[1])


def _rollout_values(scenario: str, steps: int = 60, n: int = 3) -> np.ndarray:
    """A short single- and vector-env rollout's observations, rewards, reference and wrench, as one vector."""
    parts: list[np.ndarray] = []
    acts = np.random.default_rng(7).uniform(-0.3, 0.3, (steps, n, 6))
    env = ROVTrackEnv(scenario)
    obs, info = env.reset(seed=11)
    parts.append(obs)
    for k in range(steps):
        obs, r, _, _, info = env.step(acts[k, 0])
        parts += [obs, np.float64(r), info["eta_d"], info["tau_applied"]]
    venv = ROVTrackVectorEnv(n, scenario)
    obs, _ = venv.reset(seed=11)
    parts.append(obs)
    for k in range(steps):
        obs, r, _, _, info = venv.step(acts[k])
        parts += [obs, r, info["eta"]]
    return np.concatenate([np.ravel(np.asarray(x, dtype=float)) for x in parts])


#: The rollouts of the code before the reference suite (commit 1316ffe): written where their SHA-256 equalled the
#: digests pinned on that code. The suite must leave these scenarios as they were; the tolerance, not bit
#: equality, holds across machines (the BLAS kernels differ by CPU: tests/test_paper_regression.py).
SUITE_REFERENCE = Path(__file__).parent / "data" / "suite_rollout_reference.npz"


@pytest.mark.parametrize("scenario", ["field", "paper-example-1", "paper-example-2"])
def test_paper_and_field_scenarios_match_the_code_before_the_suite(scenario):
    np.testing.assert_allclose(_rollout_values(scenario), np.load(SUITE_REFERENCE)[scenario], rtol=1e-9, atol=1e-9)


# ---------------------------------------------------------------- tasks and ids
def test_every_registered_id_passes_check_env():
    ids = [k for k in gym.registry if k.startswith("ROVTrack")]
    assert {rov_gym.task_env_id(name) for name in rov_gym.SCENARIOS} <= set(ids)
    for env_id in ids:
        env = gym.make(env_id, duration=0.5)
        check_env(env.unwrapped, skip_render_check=True)
        env.close()


def test_task_ids_name_the_tasks():
    assert rov_gym.task_env_id("suite-survey") == "ROVTrack-Survey-v0"
    assert rov_gym.task_env_id("paper-example-1") == "ROVTrack-PaperExample1-v0"
    assert gym.make("ROVTrack-Survey-v0").unwrapped.scenario.name == "suite-survey"
    venv = gym.make_vec("ROVTrack-Mixed-v0", num_envs=2)
    assert venv.scenario.name == "suite-mixed"


def test_seed_sets_are_disjoint_across_tasks_and_from_field():
    sets = []
    for name in ("field", *SUITE_TASKS):
        sc = get_scenario(name)
        sets.append({name: set(sc.train_seeds) | set(sc.validation_seeds) | set(sc.test_seeds)})
    for i, a in enumerate(sets):
        for b in sets[i + 1:]:
            (na, sa), (nb, sb) = next(iter(a.items())), next(iter(b.items()))
            assert not sa & sb, (na, nb)


def test_the_mixture_never_draws_the_held_out_family():
    venv = ROVTrackVectorEnv(200, MIXED_TASK, duration=0.1)
    venv.reset(seed=0)
    rows = venv.sim.reference_rows
    names = [f.name for f in rows.families]
    assert HELD_OUT_FAMILY not in names and len(names) == len(FAMILIES) - 1
    assert set(np.unique(rows.choice)) == set(range(len(names)))  # every training family is drawn
    assert HELD_OUT_FAMILY in [get_scenario(t).trajectory for t in BENCHMARK_TASKS]


def test_field_conditions_are_kept_by_every_suite_task():
    field = get_scenario("field")
    for task in SUITE_TASKS:
        sc = get_scenario(task)
        assert (sc.actuator, sc.dt, sc.duration, sc.randomization, sc.eta0) == (
            field.actuator, field.dt, field.duration, field.randomization, field.eta0)


# ---------------------------------------------------------------- user references
class Circle:
    """A user's reference of time alone (a class with evaluate(t))."""

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        z = np.zeros(t.shape + (6,))
        p, v, a = z.copy(), z.copy(), z.copy()
        p[..., 0], p[..., 1] = 2 * np.sin(0.1 * t), 2 * (1 - np.cos(0.1 * t))
        v[..., 0], v[..., 1] = 0.2 * np.cos(0.1 * t), 0.2 * np.sin(0.1 * t)
        a[..., 0], a[..., 1] = -0.02 * np.sin(0.1 * t), 0.02 * np.cos(0.1 * t)
        return p, v, a


@pytest.mark.parametrize("reference", [Circle(), LissajousFamily(amplitude_xy=(1.0, 2.0))])
def test_user_references_run_in_the_single_and_the_vector_env(reference):
    single = gym.make("ROVTrack-Field-v0", trajectory=reference, duration=0.5)
    obs, _ = single.reset(seed=3)
    venv = gym.make_vec("ROVTrack-Field-v0", num_envs=2, trajectory=reference, duration=0.5)
    vobs, _ = venv.reset(seed=[3, 4])
    np.testing.assert_array_equal(obs, vobs[0])
    for _ in range(5):
        obs, *_ = single.step(np.zeros(6, dtype=np.float32))
        vobs, *_ = venv.step(np.zeros((2, 6), dtype=np.float32))
    np.testing.assert_array_equal(obs, vobs[0])


# ---------------------------------------------------------------- named errors
@pytest.mark.parametrize(("make", "error", "match"), [
    (lambda: HelixRanges(radius=(-1.0, 2.0)), ValueError, r"radius\[0\] must be finite and in \[0.1, 100\], got -1"),
    (lambda: HelixRanges(radius=(4.0, 3.0)), ValueError, r"radius must be \(low, high\) with low <= high"),
    (lambda: HelixRanges(radius="big"), TypeError, "radius must hold real numbers"),
    (lambda: HelixRanges(radius=(1.0, 2.0, 3.0)), ValueError, r"radius must be a number or a pair"),
    (lambda: HelixRanges(directions=(0,)), ValueError, "directions must be a non-empty tuple of -1"),
    (lambda: HelixRanges(yaw_modes=("spin",)), ValueError, r"yaw_modes must be a non-empty tuple from \('rate'"),
    (lambda: HelixFamily(radiuss=(1, 2)), ValueError, r"unknown helix-family family parameter key\(s\) \['radiuss'\]"),
    (lambda: HelixFamily(ranges=StationRanges()), TypeError, "ranges of the 'helix-family' family must be"),
    (lambda: make_family("circle"), ValueError, r"unknown reference family 'circle'; valid names"),
    (lambda: WaypointFamily(n_legs=0), ValueError, "n_legs must be an integer in \\[1, 100\\], got 0"),
    (lambda: SurveyFamily(first_turns=(2,)), ValueError, "first_turns must be a non-empty tuple"),
    (lambda: StationRanges(acceleration=0.1), ValueError, r"acceleration must be >= 2 \(2/e\^2\) omega_max"),
    (lambda: StationRanges(tilt=(0.0, 1.0)), ValueError, r"tilt\[1\] must be finite and in \[0, 0.6\], got 1"),
    (lambda: mixture(["helix-family", "helix-family"]), ValueError, "families must not repeat a name"),
    (lambda: mixture("survey"), TypeError, "families must be a non-empty list of names"),
    (lambda: mixture(["survey"], {"station": {}}), ValueError, r"unknown family_kwargs key\(s\) \['station'\]"),
    (lambda: ROVTrackEnv("suite-survey", trajectory_kwargs={"speeed": 1}), ValueError,
     r"unknown survey family parameter key\(s\) \['speeed'\]"),
    (lambda: ROVTrackEnv("suite-mixed", trajectory_kwargs={"family": 1}), ValueError,
     r"unknown mixed trajectory_kwargs key\(s\) \['family'\]"),
    (lambda: ROVTrackEnv("field", trajectory="circle"), ValueError,
     r"unknown trajectory 'circle'; valid names: \['helix', 'setpoint'\], the families \['helix-family'"),
])
def test_every_new_parameter_has_a_named_error(make, error, match):
    with pytest.raises(error, match=match):
        make()


USER_MODULE = '''
import numpy as np


class Line:
    """A straight line at ``speed`` m/s along x."""

    def __init__(self, speed=0.2):
        self.speed = speed

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        p, v, a = (np.zeros(t.shape + (6,)) for _ in range(3))
        p[..., 0], v[..., 0] = self.speed * t, self.speed
        return p, v, a
'''


def test_a_reference_named_module_colon_name_is_imported_and_checked(tmp_path):
    module = tmp_path / "user_refs.py"
    module.write_text(USER_MODULE)
    env = ROVTrackEnv("field", trajectory=f"{module}:Line", duration=0.5)
    env.reset(seed=0)
    obs, *_ = env.step(np.zeros(6))
    assert obs[12] == pytest.approx(0.2 * env.dt) and obs[18] == pytest.approx(0.2)
    fast = get_scenario("field", trajectory=f"{module}:Line", trajectory_kwargs={"speed": 5.0}, duration=0.5)
    with pytest.warns(UserWarning, match="asks more than the vehicle can give: horizontal speed"):
        ROVTrackEnv(fast)
    with pytest.raises(ValueError, match="has no attribute 'Circle'"):
        ROVTrackEnv("field", trajectory=f"{module}:Circle")
