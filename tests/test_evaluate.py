"""Tests of the evaluate package on short scenarios: runner, policy resolution, identical episodes, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from evaluate import cli
from evaluate.cli_common import parse_seeds
from evaluate.engine import runner
from evaluate.engine.policies import ResolvedPolicy, parse_overrides, resolve_policy
from evaluate.engine.runner import RunSpec, check_identical_episodes, run
from evaluate.engine.tasks import run_many
from evaluate.metrics.tracking import metric_windows

THIS = Path(__file__).resolve()
SHORT = {"duration": 0.3}


# ------------------------------------------------------------------ stand-in user controllers
class PDController:
    """A user controller with the SB3 predict signature: PD on the pose error, in the body frame only roughly."""

    def __init__(self, env, kp: float = 20.0, kd: float = 8.0) -> None:
        self.scale = np.asarray(env.action_scale, dtype=float)
        self.kp, self.kd = float(kp), float(kd)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        o = np.atleast_2d(observation)
        e = o[:, 12:18] - o[:, :6]
        e[:, 3:] = (e[:, 3:] + np.pi) % (2 * np.pi) - np.pi
        tau = self.kp * e - self.kd * o[:, 6:12]
        return np.clip(tau / self.scale, -1.0, 1.0).astype(np.float32), state


class ConstantAction:
    """Built through ``from_env``: the same normalised action in every step."""

    def __init__(self, scale, value: float = 0.0) -> None:
        self.scale, self.value = scale, value

    @classmethod
    def from_env(cls, env, value: float = 0.0):
        return cls(env.action_scale, value)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        n = np.atleast_2d(observation).shape[0]
        return np.full((n, 6), self.value, dtype=np.float32), state


class NoArgs:
    """Constructed without arguments (no env)."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.zeros((np.atleast_2d(observation).shape[0], 6), dtype=np.float32), state


PD = f"{THIS}:PDController"


# ------------------------------------------------------------------ policy specs
def test_parse_overrides_values_and_tuples() -> None:
    assert parse_overrides("gamma=2,tc=7.5,switching='sign',flag=true,v=(1, 2,3)") == {
        "gamma": 2, "tc": 7.5, "switching": "sign", "flag": True, "v": (1, 2, 3)}
    with pytest.raises(ValueError, match="key=value"):
        parse_overrides("gamma")


def test_resolve_named_with_overrides_and_dict() -> None:
    from rov_gym import ROVTrackEnv

    env = ROVTrackEnv("paper-example-2", **SHORT)
    rp = resolve_policy("M4:gamma=2,tc=7", env)
    assert isinstance(rp, ResolvedPolicy) and rp.kind == "named"
    assert rp.label == "M4[gamma=2,tc=7]" and rp.overrides == {"gamma": 2, "tc": 7}
    assert rp.params["tc"] == 7.0 and rp.params["gamma"] == [2.0] * 6
    assert np.allclose(resolve_policy({"name": "M1", "k10": 3.0}, env).params["k10"], 3.0)
    assert resolve_policy({"M2": {"k21": 1.0}}, env).overrides == {"k21": 1.0}
    obs, _ = env.reset(seed=0)
    a, _ = rp.predict(obs[None], episode_start=np.array([True]))
    assert a.shape == (1, 6) and a.dtype == np.float32


@pytest.mark.parametrize("bad", ["M9", "m4", "nonsense", "no_such_module_xyz:Foo"])
def test_bad_policy_lists_valid_names(bad: str) -> None:
    from rov_gym import ROVTrackEnv

    env = ROVTrackEnv("paper-example-2", **SHORT)
    with pytest.raises(ValueError) as info:
        resolve_policy(bad, env)
    msg = str(info.value)
    assert all(name in msg for name in ("M1", "M2", "M3", "M4")) and "module:Class" in msg


def test_user_class_forms() -> None:
    from rov_gym import ROVTrackEnv

    env = ROVTrackEnv("paper-example-2", **SHORT)
    rp = resolve_policy(f"{PD}:kp=5", env)
    # (a file path is imported as its own module, so compare class names, not classes)
    assert rp.kind == "class" and type(rp.policy).__name__ == "PDController" and rp.policy.kp == 5.0
    rc = resolve_policy(f"{THIS}:ConstantAction:value=0.25", env)
    assert type(rc.policy).__name__ == "ConstantAction" and rc.policy.value == 0.25  # built by from_env
    assert type(resolve_policy(f"{THIS}:NoArgs", env).policy).__name__ == "NoArgs"
    # the importable-module form works too (the tests directory is on sys.path under pytest)
    assert isinstance(resolve_policy("test_evaluate:PDController", env).policy, PDController)
    with pytest.raises(ValueError, match="no attribute"):
        resolve_policy(f"{THIS}:Missing", env)


def test_sb3_model_zip_is_loaded_and_deterministic(tmp_path: Path) -> None:
    sb3 = pytest.importorskip("stable_baselines3")
    from rov_gym import ROVTrackEnv

    env = ROVTrackEnv("paper-example-2", **SHORT)
    model = sb3.PPO("MlpPolicy", env, n_steps=16, batch_size=16, device="cpu", seed=0)
    (tmp_path / "agent").mkdir()
    model.save(tmp_path / "agent" / "best_model.zip")
    for spec in (tmp_path / "agent" / "best_model.zip", tmp_path / "agent"):
        rp = resolve_policy(str(spec), env)
        assert rp.kind == "sb3" and rp.params["algorithm"] == "PPO"
        obs = np.stack([env.reset(seed=s)[0] for s in (0, 1)])
        a1, _ = rp.predict(obs, deterministic=False)  # always deterministic
        a2, _ = rp.predict(obs, deterministic=False)
        assert a1.shape == (2, 6)
        np.testing.assert_array_equal(a1, a2)


# ------------------------------------------------------------------ runner
def test_metric_windows_roles() -> None:
    w, roles = metric_windows(70.0, 5.0, 20.0)
    assert w == {"t>=0.0s": 0.0, "t>=5.0s": 5.0, "t>=20.0s": 20.0}
    assert roles == {"whole": "t>=0.0s", "tc": "t>=5.0s", "ss": "t>=20.0s"}
    w, roles = metric_windows(0.3, 5.0, 20.0)  # windows past the end are left out
    assert w == {"t>=0.0s": 0.0} and roles == {"whole": "t>=0.0s"}


def test_runner_alignment_effort_and_chattering_exact() -> None:
    """A constant action on the ideal actuator: tau_request is constant over all T control periods."""
    value = 1e-5  # 1 N and 1 N·m
    r = run(RunSpec("paper-example-1", f"{THIS}:ConstantAction:value={value}", seeds=[0],
                    overrides={"duration": 0.2}, decimate=10))
    scale = np.full(6, 1e5)  # paper-example-1's ideal box
    tau = float(np.float32(value)) * scale  # actions are float32
    T, dt = 200, 1e-3
    np.testing.assert_allclose(r.metrics["effort"], [np.sum(tau**2) * T * dt], rtol=1e-9)
    np.testing.assert_allclose(r.metrics["effort_per_dof"], [tau**2 * T * dt], rtol=1e-9)
    np.testing.assert_array_equal(r.metrics["chattering"], np.zeros((1, 6)))  # no change after the first request
    np.testing.assert_allclose(r.metrics["max_abs_tau"], [tau], rtol=1e-6)
    assert r.metrics["saturated_fraction"][0] == 0.0
    assert r.series["t"].shape == (21,) and r.series["eta"].shape == (1, 21, 6)
    np.testing.assert_allclose(r.series["t"][1] - r.series["t"][0], 10 * dt)
    # the error at t = 0 is eta0 - eta*, with the angles wrapped
    np.testing.assert_allclose(r.series["error"][0, 0], -np.array([1, 1, 6, 0.5, 0.5, 0.5]), rtol=1e-6)
    assert not r.metrics["diverged"].any() and r.steps == T


def test_identical_episodes_across_policies_on_field() -> None:
    seeds = [11, 12, 13]
    specs = [RunSpec("field", PD, seeds=seeds, overrides={"duration": 0.5}, variant="field"),
             RunSpec("field", f"{PD}:kp=2,kd=1", seeds=seeds, overrides={"duration": 0.5}, variant="field"),
             RunSpec("field", "M1", seeds=seeds, overrides={"duration": 0.5}, variant="field")]
    rs = run_many(specs, progress=False)
    a, b, c = rs
    # the controls differ, so the trajectories do ...
    assert not np.allclose(a.series["eta"][:, -1], b.series["eta"][:, -1])
    # ... but what the environment drew for each seed does not
    for other in (b, c):
        assert other.fingerprints == a.fingerprints
        for key in ("obs0", "plant", "current"):
            np.testing.assert_array_equal(other.episodes[key], a.episodes[key])
        np.testing.assert_allclose(other.series["noise"], a.series["noise"], atol=1e-9)
    assert np.abs(a.series["noise"]).max() > 0  # there is noise to compare
    assert len(set(a.fingerprints)) == 3  # different seeds, different episodes
    plant = a.episodes["plant"]
    assert not np.allclose(plant[0], plant[1])  # the plant is randomised per seed
    assert check_identical_episodes(rs) == {"groups": {"run/field": True}, "all": True}
    # a different seed list is another episode set
    d = run(RunSpec("field", PD, seeds=[14, 12, 13], overrides={"duration": 0.5}, variant="field"))
    assert d.fingerprints[0] != a.fingerprints[0] and d.fingerprints[1:] == a.fingerprints[1:]


def test_shared_policy_instance_gives_the_same_results() -> None:
    specs = [RunSpec("paper-example-2", "M4", overrides=SHORT, variant="benzon"),
             RunSpec("paper-example-2", "M4", overrides={**SHORT, "current_ned": (0.1, 0.05, 0.0)},
                     variant="current"),
             RunSpec("paper-example-2", "M4", overrides={**SHORT, "actuator": "ideal"}, variant="ideal")]
    shared = run_many(specs, progress=False, share=True)
    alone = run_many(specs, progress=False, share=False)
    for x, y in zip(shared, alone, strict=True):
        for key in x.metrics:
            np.testing.assert_array_equal(x.metrics[key], y.metrics[key], err_msg=f"{x.key} {key}")
    assert not np.allclose(shared[0].metrics["rmse[t>=0.0s]"], shared[1].metrics["rmse[t>=0.0s]"])


def test_divergence_is_recorded(monkeypatch: pytest.MonkeyPatch) -> None:
    r = run(RunSpec("paper-example-1", f"{THIS}:ConstantAction:value=1.0", overrides={"duration": 1.0}))
    assert r.metrics["diverged"].all()
    assert 0 < r.metrics["t_end"][0] < 1.0
    assert np.isnan(r.metrics["rmse[t>=0.0s]"]).all()


def test_memory_batches_give_the_same_results(monkeypatch: pytest.MonkeyPatch) -> None:
    spec = RunSpec("field", PD, seeds=[1, 2, 3], overrides={"duration": 0.2})
    whole = run(spec)
    one = runner.episode_record_bytes(spec.built_scenario.n_steps)
    monkeypatch.setattr(runner, "MEMORY_BUDGET", 1.5 * one)  # one episode per batch
    assert runner._batches(spec) == [[1], [2], [3]]
    parts = run(spec)
    assert parts.fingerprints == whole.fingerprints and parts.seeds == [1, 2, 3]
    np.testing.assert_allclose(parts.metrics["rmse[t>=0.0s]"], whole.metrics["rmse[t>=0.0s]"], rtol=1e-12)


# ------------------------------------------------------------------ command line
def _cli(args: list[str], capsys: pytest.CaptureFixture) -> tuple[int, str, str]:
    rc = cli.main(args)
    out, err = capsys.readouterr()
    return rc, out, err


def test_cli_run_writes_every_output(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "res"
    rc, stdout, err = _cli(["--scenario", "paper-example-2", "--policies", "M1", PD, "--seeds", "0",
                            "--set", "duration=0.5", "--out", str(out), "--latex", "--workers", "1",
                            "--no-progress"], capsys)
    assert rc == 0, err
    for name in ("report.md", "tables.md", "tables.csv", "tables.tex", "results.json", "config.json"):
        assert (out / name).is_file(), name
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["versions"]["rovtrack"] and "--latex" in cfg["command"]
    assert cfg["scenarios"]["run/paper-example-2"]["duration"] == 0.5
    assert [r["policy"]["label"] for r in cfg["runs"]] == ["M1", "test_evaluate:PDController"]
    assert cfg["runs"][0]["policy"]["params"]["k10"] is not None and cfg["identical_episodes"]["all"]
    assert "git" in cfg
    res = json.loads((out / "results.json").read_text())
    assert {r["policy"] for r in res["runs"]} == {"M1", "test_evaluate:PDController"}
    npz = sorted((out / "series").glob("*.npz"))
    assert len(npz) == 2
    with np.load(npz[0]) as z:
        assert z["eta"].shape[0] == 1 and z["t"].size == z["eta"].shape[1]
    figs = {p.name for p in (out / "figures").glob("*.png")}
    for kind in ("trajectory3d", "tracking", "errors", "control", "rmse"):
        assert f"run_paper-example-2_{kind}.png" in figs
    assert "figures/run_paper-example-2_rmse.png" in (out / "report.md").read_text()
    assert "E_x" in (out / "tables.md").read_text() and "\\toprule" in (out / "tables.tex").read_text()


def test_cli_refuses_existing_results_without_overwrite(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "res"
    out.mkdir()
    (out / "keep.txt").write_text("precious")
    args = ["--policies", PD, "--set", "duration=0.1", "--out", str(out), "--no-figures", "--no-progress",
            "--workers", "1"]
    rc, _, err = _cli(args, capsys)
    assert rc == 2 and "--overwrite" in err
    assert (out / "keep.txt").read_text() == "precious"
    # not a results directory: refused even with --overwrite
    rc, _, err = _cli([*args, "--overwrite"], capsys)
    assert rc == 2 and "not a results directory" in err and (out / "keep.txt").exists()
    # a results directory is replaced with --overwrite only
    res = tmp_path / "res2"
    assert _cli([*args[:-6], "--out", str(res), "--no-figures", "--no-progress", "--workers", "1"], capsys)[0] == 0
    stamp = json.loads((res / "config.json").read_text())["created_utc"]
    rc, _, err = _cli([*args[:-6], "--out", str(res), "--no-figures", "--no-progress", "--workers", "1"], capsys)
    assert rc == 2 and "--overwrite" in err
    assert json.loads((res / "config.json").read_text())["created_utc"] == stamp
    rc, _, err = _cli([*args[:-6], "--out", str(res), "--no-figures", "--no-progress", "--workers", "1",
                       "--overwrite"], capsys)
    assert rc == 0, err


def test_cli_bad_names_list_the_valid_ones(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    rc, _, err = _cli(["--scenario", "paper-example-3", "--out", str(tmp_path / "a")], capsys)
    assert rc == 2 and all(s in err for s in ("field", "paper-example-1", "paper-example-2"))
    rc, _, err = _cli(["--policies", "M5", "--out", str(tmp_path / "b")], capsys)
    assert rc == 2 and all(s in err for s in ("M1", "M2", "M3", "M4"))
    rc, _, err = _cli(["--set", "tcc=7", "--out", str(tmp_path / "c")], capsys)
    assert rc == 2 and "tc" in err and "valid fields" in err
    assert not any(tmp_path.iterdir())  # nothing written


def test_cli_seeds_parsing() -> None:
    assert parse_seeds(["0", "3-5", "7,9"]) == [0, 3, 4, 5, 7, 9]
    with pytest.raises(ValueError, match="bad seed"):
        parse_seeds(["a"])


def test_paper_command_smoke(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """The paper reproduction on 0.3 s episodes (structure of the report only; no figures)."""
    out = tmp_path / "paper"
    rc, stdout, err = _cli(["paper", "--set", "duration=0.3", "--out", str(out), "--no-figures", "--no-progress",
                            "--workers", "1", "--no-beyond"], capsys)
    assert rc == 0, err
    text = (out / "report.md").read_text()
    for needle in ("Table 4 of the paper", "Ratio M4 / best other method", "Which of the paper's claims hold",
                   "Example 1", "bluerov2_cg0", "benzon", "ideal", "current", "bound (s)"):
        assert needle in text, needle
    analysis = json.loads((out / "results.json").read_text())["paper_analysis"]
    assert set(analysis["example1"]) == {"bluerov2", "bluerov2_cg0", "benzon"}
    assert [row["tc"] for row in analysis["example1"]["bluerov2"]] == [4.0, 5.0, 6.0, 7.0, 8.0, 9.0]
    assert analysis["example1"]["bluerov2"][0]["bound"] == pytest.approx(2 * 2 / 3 * 4.0)
    assert set(analysis["example2"]) == {"benzon", "ideal", "current"}
    # the paper's own ratios, from its Table 4
    assert analysis["paper_ratio"]["best_other"][0] == "M1"
    assert analysis["paper_ratio"]["ratio"][0] == pytest.approx(1.5701e-2 / 1.8044e-2)


def test_residual_policy_by_name_matches_m4_start_and_runs():
    """'M4+residual' resolves to the shipped residual policy; it acts and differs from plain M4."""
    import numpy as np

    from evaluate.engine.policies import resolve_policy
    from rov_gym import ROVTrackVectorEnv

    env = ROVTrackVectorEnv(2, scenario="field", duration=0.2)
    obs, _ = env.reset(seed=0)
    rp = resolve_policy("M4+residual", env)
    assert rp.label == "M4+residual"
    m4 = resolve_policy("M4", env)
    start = np.ones(2, dtype=bool)
    a_res, _ = rp.policy.predict(obs, episode_start=start)
    a_m4, _ = m4.policy.predict(obs, episode_start=start)
    assert a_res.shape == (2, 6) and np.all(np.abs(a_res) <= 1)
    assert np.abs(a_res - a_m4).max() > 0


def test_tc_window_follows_the_controllers_own_tc() -> None:
    """Tc has one owner: ``M4:tc=7`` runs with Tcs = Tcr = 7 s, so its "t ≥ Tc" window and its before-Tc
    saturation start/end at 7 s; M1 (no predefined time) keeps the scenario's Tc = 5 s."""
    over = {"duration": 9.0}
    m4 = run(RunSpec("paper-example-1", "M4:tc=7", seeds=[0], overrides=over))
    m4_tcs = run(RunSpec("paper-example-1", "M4:tcs=6,tcr=8", seeds=[0], overrides=over))
    m1 = run(RunSpec("paper-example-1", "M1", seeds=[0], overrides=over))
    assert (m4.tc, m4.window_roles["tc"]) == (7.0, "t>=7.0s")
    assert m4.tc_source == "policy M4 (tcs=7, tcr=7)"
    assert (m4_tcs.tc, m4_tcs.window_roles["tc"]) == (8.0, "t>=8.0s")
    assert (m1.tc, m1.tc_source, m1.window_roles["tc"]) == (5.0, "scenario", "t>=5.0s")
    # the same controller with Tc owned by the scenario instead: every Tc-dependent figure must agree
    over = {"duration": 9.0, "actuator": "benzon"}  # thrusters that saturate before Tc
    own = run(RunSpec("paper-example-1", "M4:tc=7", seeds=[0], overrides=over))
    scen = run(RunSpec("paper-example-1", "M4", seeds=[0], overrides={**over, "tc": 7.0}))
    assert own.window_roles == scen.window_roles and own.tc == scen.tc == 7.0
    before = own.metrics["saturated_fraction_before_tc"][0]
    assert 0.0 < before < 1.0 and before == scen.metrics["saturated_fraction_before_tc"][0]
    np.testing.assert_array_equal(own.metrics["rmse[t>=7.0s]"], scen.metrics["rmse[t>=7.0s]"])


def _blas_variable_in_child(name: str) -> str | None:
    import os

    return os.environ.get(name)


def test_evaluation_workers_load_numpy_with_one_blas_thread(monkeypatch):
    """The spawned workers of ``run_many`` see one BLAS thread each; the parent's environment is restored."""
    import multiprocessing as mp

    from evaluate.engine.tasks import BLAS_THREAD_VARIABLES, single_threaded_blas_children

    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "7")
    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    with single_threaded_blas_children():
        pool = mp.get_context("spawn").Pool(1)
    with pool:
        seen = pool.map(_blas_variable_in_child, BLAS_THREAD_VARIABLES)
    assert seen == ["1"] * len(BLAS_THREAD_VARIABLES)
    import os

    assert os.environ["OPENBLAS_NUM_THREADS"] == "7" and "MKL_NUM_THREADS" not in os.environ


def test_error_by_window_pools_samples_and_matches_the_runners_window_rmse() -> None:
    """Over ``[Tc, end)`` the windows' attitude and position RMS are the root of the episodes' mean of the runner's
    per-episode mean squares after Tc; two windows split it by their sample counts; bad edges are refused."""
    from evaluate.studies.error_windows import error_by_window, window_table
    from rov_gym import get_scenario

    seeds = list(get_scenario("suite-helix").validation_seeds[:2])
    whole = error_by_window("M4", "suite-helix", seeds, [5.0])
    ref = run(RunSpec(scenario="suite-helix", policy="M4", seeds=seeds))
    for key, metric in (("attitude", "rmse_attitude"), ("position", "rmse_position")):
        expected = np.sqrt(np.mean(ref.windowed(metric, "tc") ** 2))
        assert whole[key][0] == pytest.approx(expected, rel=1e-6)  # the stored series are float32
    split = error_by_window("M4", "suite-helix", seeds, [5.0, 10.0])
    t = ref.series["t"]
    n1, n2 = np.sum((t >= 5.0) & (t < 10.0)), np.sum(t >= 10.0)
    pooled = np.sqrt((n1 * split["attitude"][0] ** 2 + n2 * split["attitude"][1] ** 2) / (n1 + n2))
    assert pooled == pytest.approx(whole["attitude"][0], rel=1e-6)
    assert split["attitude"][0] > split["attitude"][1]  # M4's attitude transient decays after Tc
    assert "| M4 | " in window_table({"M4": split}, [5.0, 10.0])
    with pytest.raises(ValueError, match="edges must be a non-empty increasing"):
        error_by_window("M4", "suite-helix", seeds, [10.0, 5.0])
