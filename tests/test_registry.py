"""One policy registry (``agents.registry``): ``make_policy``, ``python -m evaluate list`` and ``--policies`` know
the same names; every run's label is unique and names what ran; a policy's own predefined time is a typed method.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import gymnasium as gym
import pytest

import rov_gym  # noqa: F401 - registers ROVTrack-v0
from agents import POLICIES, VARIANTS, make_policy, policy_names
from agents.residual import PRETRAINED_DIR, SHIPPED, ResidualPolicy, shipped_policies
from evaluate import cli
from evaluate.engine.policies import resolve_policy
from evaluate.engine.runner import policy_tc


@pytest.fixture(scope="module")
def env():
    e = gym.make("ROVTrack-v0", scenario="field")
    yield e
    e.close()


def _listed(capsys: pytest.CaptureFixture) -> tuple[list[str], str]:
    assert cli.main(["list"]) == 0
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if ln.startswith("named policies:"))
    return [n.strip() for n in line.partition(":")[2].split(",")], out


def test_registry_names_the_controllers_and_every_shipped_policy() -> None:
    assert policy_names() == [*POLICIES, *SHIPPED]
    assert list(POLICIES) == ["M1", "M2", "M3", "M4"]
    assert {"M4+residual", "PPO", "SAC"} <= set(SHIPPED)
    # every shipped actor file is registered under its metadata's name
    for path in PRETRAINED_DIR.glob("*.json"):
        assert SHIPPED[json.loads(path.read_text())["name"]] == path


def test_list_make_policy_and_policies_accept_the_same_names(env, capsys: pytest.CaptureFixture) -> None:
    listed, text = _listed(capsys)
    assert listed == policy_names()
    for variant in VARIANTS:  # the documented one-line variants are shown as examples
        assert variant in text
    for name in [*listed, *VARIANTS]:
        made = make_policy(name, env)
        resolved = resolve_policy(name, env)
        assert type(made) is type(resolved.policy), name
    for bad in ("M5", "PPO2", "M4+XYZ"):
        with pytest.raises(ValueError, match="unknown policy"):
            make_policy(bad, env)
        with pytest.raises(ValueError, match="unknown policy"):
            resolve_policy(bad, env)


def test_make_policy_builds_the_shipped_residual(env) -> None:
    pol = make_policy("M4+residual", env)
    assert isinstance(pol, ResidualPolicy) and pol.name == "M4+residual" and pol.base.name == "M4"
    assert make_policy("M4:leakage=1", env).leakage.tolist() == [1.0] * 6
    assert make_policy("m4", env, tc=7).tc == 7.0  # controllers case-insensitive, keyword overrides win
    assert make_policy("PPO", env, seed=1).metadata["seed"] == 1


def test_a_new_shipped_policy_only_adds_files(tmp_path: Path) -> None:
    for suffix in (".json", ".npz"):
        shutil.copy(PRETRAINED_DIR / f"ppo{suffix}", tmp_path / f"m4_rl{suffix}")
    meta = json.loads((tmp_path / "m4_rl.json").read_text())
    (tmp_path / "m4_rl.json").write_text(json.dumps({**meta, "name": "M4+RL", "weights": "m4_rl.npz"}))
    assert shipped_policies(tmp_path) == {"M4+RL": tmp_path / "m4_rl.json"}
    shutil.copy(tmp_path / "m4_rl.json", tmp_path / "copy.json")
    with pytest.raises(RuntimeError, match="both named 'M4\\+RL'"):
        shipped_policies.__wrapped__(tmp_path)


def _run(args: list[str], out: Path, capsys: pytest.CaptureFixture) -> tuple[int, str]:
    rc = cli.main(["--scenario", "field", "--seeds", "100000", "--set", "duration=0.2", "--out", str(out),
                   "--workers", "1", "--no-progress", "--no-figures", "--policies", *args])
    return rc, capsys.readouterr().err


def test_every_run_label_is_unique_and_names_what_ran(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    other = str(PRETRAINED_DIR / "seeds" / "ppo_seed1.json")
    rc, err = _run(["PPO", f"PPO:path={other}", "PPO:seed=0"], tmp_path / "ok", capsys)
    assert rc == 0, err
    labels = [r["policy"] for r in json.loads((tmp_path / "ok" / "results.json").read_text())["runs"]]
    assert labels == ["PPO", f"PPO:path={other}", "PPO:seed=0"]
    # the same policy twice is refused before anything runs, naming both specs
    rc, err = _run(["PPO", "PPO:seed=1", "PPO:seed=1"], tmp_path / "dup", capsys)
    assert rc == 2 and "PPO:seed=1" in err and not (tmp_path / "dup").exists()
    rc, err = _run(["M4:gamma=2", "M4:gamma=2"], tmp_path / "dup2", capsys)
    assert rc == 2 and "both run as" in err


def test_predefined_time_is_a_method_of_the_policies(env) -> None:
    tc = env.unwrapped.tc
    assert make_policy("M1", env).predefined_time() is None and make_policy("M2", env).predefined_time() is None
    assert make_policy("M3", env, tc=6).predefined_time() == 6.0
    assert make_policy("M4", env, tcs=6, tcr=8).predefined_time() == 8.0
    assert make_policy("M4+residual", env, tcs=6, tcr=8).predefined_time() == 8.0  # the base's
    assert make_policy("PPO", env).predefined_time() is None  # trained from scratch: no base controller
    assert policy_tc(make_policy("M4", env, tcs=6, tcr=8), tc) == (8.0, "policy M4 (tcs=6, tcr=8)")
    assert policy_tc(make_policy("M3", env, tc=6), tc) == (6.0, "policy M3 (tc=6)")
    assert policy_tc(make_policy("M4+residual", env), tc) == (tc, f"policy M4 (tcs={tc:g}, tcr={tc:g})")
    for name in ("M1", "PPO"):
        assert policy_tc(make_policy(name, env), 3.0) == (3.0, "scenario")

    class Duck:  # a user policy with tc-like attributes but no predefined_time: the scenario's Tc
        tc = tcs = tcr = 99.0

        def settling_time_bound(self) -> float:
            return 1.0

    assert policy_tc(Duck(), 3.0) == (3.0, "scenario")
