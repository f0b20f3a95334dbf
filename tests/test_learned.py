"""Seed discipline, the statistics across training seeds, and the learned-baselines table's helpers."""

from __future__ import annotations

import numpy as np
import pytest

from evaluate.metrics.rl_stats import aggregate_with_ci, iqm, probability_of_improvement, stratified_bootstrap_ci
from rov_gym.scenarios import SCENARIOS, get_scenario


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_published_seed_sets_are_disjoint(name):
    sc = SCENARIOS[name]
    sets = [set(sc.train_seeds), set(sc.validation_seeds), set(sc.test_seeds)]
    assert not (sets[0] & sets[1]) and not (sets[0] & sets[2]) and not (sets[1] & sets[2])


def test_field_publishes_all_three_seed_sets():
    sc = get_scenario("field")
    assert len(sc.train_seeds) >= 1000 and len(sc.validation_seeds) >= 50 and len(sc.test_seeds) >= 100
    assert sc.eval_seeds == sc.validation_seeds  # the former name


def test_overlapping_seed_sets_are_refused():
    with pytest.raises(ValueError, match="validation_seeds and test_seeds must be disjoint"):
        get_scenario("field", test_seeds=(100_000, 7_000_000))


def test_iqm_trims_a_quarter_each_side():
    x = np.array([[0.0, 1.0, 2.0, 3.0], [4.0, 5.0, 6.0, 100.0]])  # 8 scores: the middle 4 are 2..5
    assert iqm(x) == pytest.approx(3.5)
    lo, hi = stratified_bootstrap_ci(x, reps=500)
    assert lo <= iqm(x) <= hi


def test_stratified_bootstrap_keeps_tasks():
    # every task's runs are equal: any resampling within tasks gives the same matrix, so the CI collapses
    x = np.tile(np.arange(5.0), (3, 1))
    assert stratified_bootstrap_ci(x, lambda m: float(m.mean()), reps=200) == pytest.approx((2.0, 2.0))


def test_probability_of_improvement():
    base = np.array([[1.0, 2.0, 3.0]])
    better = base + np.array([[0.1], [0.2], [0.3]])
    assert probability_of_improvement(better, base)["value"] == 1.0
    assert probability_of_improvement(base, better)["value"] == 0.0
    assert probability_of_improvement(base, base)["value"] == 0.5
    mixed = np.array([[2.0, 1.0, 4.0]])
    p = probability_of_improvement(mixed, base)
    assert p["value"] == pytest.approx(2 / 3) and p["low"] <= p["value"] <= p["high"]


def test_aggregate_reports_runs_and_tasks():
    agg = aggregate_with_ci(np.random.default_rng(0).normal(1.0, 0.1, (3, 50)), reps=200)
    assert agg["n_runs"] == 3 and agg["n_tasks"] == 50 and agg["iqm_low"] < 1.0 < agg["iqm_high"]


def test_validation_curve_is_shipped_sorted_and_drawn(tmp_path, monkeypatch):
    """train.ship stores a run's validation record (sorted by steps); evaluate learned draws it per seed."""
    import csv

    from evaluate.studies import learned
    from train.ship import validation_curve

    run = tmp_path / "run"
    run.mkdir()
    fields = ["timesteps", "mean_reward", "pos_rmse_tc", "pos_rmse_ss", "att_rmse_tc", "effort"]
    with (run / "eval_metrics.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fields)
        w.writeheader()
        for steps, v in ((500, 0.02), (0, 0.04), (1000, 0.01)):
            w.writerow({"timesteps": steps, "mean_reward": -v, "pos_rmse_tc": v, "pos_rmse_ss": v / 2,
                        "att_rmse_tc": v / 3, "effort": ""})
    curve = validation_curve(run)
    assert curve["timesteps"] == [0.0, 500.0, 1000.0] and curve["pos_rmse_tc"] == [0.04, 0.02, 0.01]
    assert np.isnan(curve["effort"]).all()
    assert validation_curve(tmp_path / "missing") == {}
    arrays = {k: np.asarray(v) for k, v in curve.items()}
    run_info = {"seed": 0, "scenario": "field", "conditions": None, "validation_seeds": [100000, 100001]}
    other = {"seed": 0, "scenario": "suite-mixed", "conditions": None, "validation_seeds": [5100000]}
    monkeypatch.setattr(learned, "validation_curves", lambda name: [{**run_info, **arrays}] if name == "M4+RL"
                        else [{**other, **arrays}] if name == "SAC" else [])
    asked = []
    monkeypatch.setattr(learned, "base_on_validation",
                        lambda sc, seeds, workers=1, conditions=None: asked.append((sc, seeds, conditions)) or
                        {"pos_rmse_tc": 0.05, "pos_rmse_ss": 0.02, "att_rmse_tc": 0.01, "effort": 5e4})
    png = learned.plot_learning_curves(["M4+RL", "SAC", "PPO"], tmp_path / "figures" / "curves.png")
    assert asked == [("field", [100000, 100001], None)]  # M4 on the first policy's validation episodes
    assert png is not None and png.stat().st_size > 10_000
    assert learned.plot_learning_curves(["PPO"], tmp_path / "none.png") is None


def test_no_seed_of_one_scenario_is_in_another_scenarios_sets():
    """rov_gym.seed_sets: each randomised task's seeds in its own block (train, validation and test, all tasks)."""
    owner: dict[int, str] = {}
    for name in sorted(SCENARIOS):
        sc = SCENARIOS[name]
        for seed in {*sc.train_seeds, *sc.validation_seeds, *sc.test_seeds}:
            assert owner.setdefault(seed, name) == name, (seed, owner[seed], name)
    assert len({o for o in owner.values()}) >= 12  # field, the suite's tasks and the ocean tiers


def test_learned_rows_are_paired_against_the_fixes_and_ppo_but_not_against_themselves():
    from evaluate.studies.learned import COLUMNS, FROM_SCRATCH, section_lines, summarize

    rng = np.random.default_rng(0)
    base = {key: rng.uniform(1.0, 2.0, 20) for key, *_ in COLUMNS}
    eps = {}
    for label, scale in (("M4", 1.0), ("M4:leakage=1", 0.8), (FROM_SCRATCH, 0.5), ("M4+RL", 0.4)):
        eps[label] = {key: scale * v for key, v in base.items()}
        eps[label]["diverged"] = np.zeros(20, dtype=bool)
    rows, _ = summarize(eps, list(eps), {})
    assert set(rows["M4+RL"]["vs"]) == {"M4:leakage=1", FROM_SCRATCH}
    assert set(rows[FROM_SCRATCH]["vs"]) == {"M4:leakage=1"}
    # every episode's M4+RL error is 0.8 x PPO's: -20 %, inside its interval
    rel = rows["M4+RL"]["vs"][FROM_SCRATCH]["pos_tc"]
    assert rel["relative"] == pytest.approx(-0.2) and rel["low"] < -0.2 < rel["high"] < 0.0
    lines, _ = section_lines("`t`", rows, {})
    assert any(f"against `{FROM_SCRATCH}`" in line for line in lines)


def test_each_training_seeds_mean_is_reported_beside_the_across_seed_statistics():
    from evaluate.studies.learned import COLUMNS, section_lines, summarize

    rng = np.random.default_rng(1)
    base = {key: rng.uniform(1.0, 2.0, 20) for key, *_ in COLUMNS}
    eps = {}
    for label, scale in (("M4", 1.0), ("M4+RL", 0.5), ("M4+RL:seed=3", 0.4), ("M4+RL:seed=4", 0.6)):
        eps[label] = {key: scale * v for key, v in base.items()}
        eps[label]["diverged"] = np.zeros(20, dtype=bool)
    rows, seeds = summarize(eps, ["M4", "M4+RL"], {"M4+RL": [3, 4]})
    means = seeds["M4+RL"]["seed_means"]
    assert means[3]["pos_ss"] == pytest.approx(0.4 * base["pos_ss"].mean())
    assert means[4]["att_tc"] == pytest.approx(0.6 * base["att_tc"].mean())
    text = "\n".join(section_lines("`t`", rows, seeds)[0])
    assert f"| M4+RL:seed=4 | {0.6 * base['pos_whole'].mean():.4g} |" in text


def test_m4_line_of_a_run_trained_under_a_tier_is_measured_under_that_tier():
    """``base_on_validation(..., conditions=TIER)``: M4 on the same validation episodes under the tier's conditions,
    which differ from the scenario's own."""
    from evaluate.studies.learned import base_on_validation
    from rov_gym import get_scenario

    seeds = list(get_scenario("suite-mixed").validation_seeds[:1])
    clean = base_on_validation("suite-mixed", seeds, duration=6.0)
    nav = base_on_validation("suite-mixed", seeds, duration=6.0, conditions="ocean-nav")
    assert clean.keys() == nav.keys() and clean["pos_rmse_tc"] != nav["pos_rmse_tc"]
