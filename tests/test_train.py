"""``python -m train``: short runs of SAC, TD3, TQC and PPO, save/reload, resume, and no silent overwrite."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

from agents.residual import NumpyActor, ResidualPolicy  # noqa: E402
from agents.residual_features import FEATURE_DIM, ResidualConfig, residual_features  # noqa: E402
from train import ALGORITHM_NAMES  # noqa: E402
from train.__main__ import main  # noqa: E402
from train.algos import ALGORITHMS, DEFAULTS, build_model, hyperparameters  # noqa: E402
from train.cli import build_parser, run  # noqa: E402
from train.envs import make_train_env  # noqa: E402

TINY = {
    "sac": ['net_arch={"pi": [16], "qf": [16]}', "learning_starts=100", "batch_size=64", "buffer_size=5000"],
    "td3": ['net_arch={"pi": [16], "qf": [16]}', "learning_starts=100", "batch_size=64", "buffer_size=5000"],
    "tqc": ['net_arch={"pi": [16], "qf": [16]}', "learning_starts=100", "batch_size=64", "buffer_size=5000",
            "n_quantiles=5", "top_quantiles_to_drop_per_net=1"],
    "ppo": ['net_arch={"pi": [16], "vf": [16]}', "n_steps=50", "batch_size=100", "n_epochs=2"],
}


def cli(algo: str, out, steps: int, *extra: str) -> list[str]:
    args = ["--algo", algo, "--steps", str(steps), "--out", str(out), "--n-envs", "4", "--train-duration", "1",
            "--eval-duration", "1", "--eval-freq", "400", "--n-eval", "2", "--checkpoint-freq", "400",
            "--no-progress", "--verbose", "0", *extra]
    for hp in TINY[algo]:
        args += ["--hp", hp]
    return args


#: M4+RL's action (wrench residual and modulation of M4's law).
TRAIN_RESIDUAL = {"authority": (0.5, 0.5, 0.5, 0, 0, 0), "modulation": ("gamma", "leakage", "surface", "reaching"),
                  "base_state": True, "error_integral": True}


def features(n: int = 32, dim: int = FEATURE_DIM) -> np.ndarray:
    return np.random.default_rng(0).uniform(-3, 3, (n, dim)).astype(np.float32)


def test_every_command_line_learner_has_a_class_and_defaults():
    assert set(ALGORITHM_NAMES) == set(ALGORITHMS) == set(DEFAULTS)


@pytest.mark.parametrize("algo", ["sac", "td3", "ppo", "tqc"])
def test_fresh_model_outputs_exactly_zero_residual(algo):
    env = make_train_env(2, ResidualConfig(), train_duration=0.5)
    hp = hyperparameters(algo, {k: json.loads(v) if v[0] in "{[" else v
                                for k, v in (h.split("=", 1) for h in TINY[algo][:1])}, n_envs=2)
    model = build_model(algo, env, hp, seed=0)
    action, _ = model.predict(features(dim=model.observation_space.shape[0]), deterministic=True)
    assert np.array_equal(action, np.zeros_like(action))


@pytest.mark.parametrize("algo", ["sac", "td3", "ppo", "tqc"])
def test_short_training_saves_and_reloads(algo, tmp_path):
    out = tmp_path / algo
    args = build_parser().parse_args(cli(algo, out, 1200))
    config, model = run(args, cli(algo, out, 1200))
    assert config["num_timesteps"] >= 1200 and model.num_timesteps == config["num_timesteps"]
    for name in ("config.json", "model.zip", "learning_curve.png", "eval_metrics.csv", "policy_final.json",
                 "policy_final.npz", "best/best_model.zip"):
        assert (out / name).exists(), name
    assert list((out / "checkpoints").glob("model_*_steps.zip"))
    assert list((out / "logs" / "run_1").glob("events.out.tfevents.*")) and (out / "logs/run_1/progress.csv").exists()
    saved = json.loads((out / "config.json").read_text())
    assert saved["seed"] == 0 and saved["segments"][0]["wall_time_s"] > 0 and "torch" in saved["versions"]
    obs = features(dim=model.observation_space.shape[0])
    a, _ = model.predict(obs, deterministic=True)
    reloaded = ALGORITHMS[algo].load(out / "model.zip", device="cpu")
    b, _ = reloaded.predict(obs, deterministic=True)
    assert np.array_equal(a, b)
    assert np.abs(a).max() > 0  # it learned something non-zero
    # the exported torch-free actor gives the same residual
    policy = ResidualPolicy.load(out / "policy_final.json", env=None)
    assert isinstance(policy.actor, NumpyActor)
    assert np.allclose(policy.actor(obs), a, atol=1e-5)
    meta = json.loads((out / "policy_final.json").read_text())
    assert meta["algo"] == algo and meta["steps"] == config["num_timesteps"] and "training_command" in meta


def _tiny_off_policy(algo: str, n_envs: int = 4, **overrides):
    env = make_train_env(n_envs, ResidualConfig(), train_duration=0.5, base="none")
    tiny = {"net_arch": {"pi": [16], "qf": [16]}, "learning_starts": 64, "batch_size": 64, "buffer_size": 5000,
            **({"n_quantiles": 5, "top_quantiles_to_drop_per_net": 1} if algo == "tqc" else {}), **overrides}
    return build_model(algo, env, hyperparameters(algo, tiny, n_envs=n_envs), seed=0)


def _build_with(monkeypatch, algo: str, cls) -> None:
    """``build_model(algo, ...)`` builds ``cls`` (a plain SB3 / sb3-contrib class) without the mixins' options."""
    def build(*args, smooth_temporal, smooth_spatial, smooth_sigma, critic_warmup, **kwargs):
        return cls(*args, **kwargs)

    monkeypatch.setitem(ALGORITHMS, algo, build)


def _actor_state(model) -> dict:
    return {k: v.clone() for k, v in model.actor.state_dict().items()}


@pytest.mark.parametrize("algo", ["sac", "tqc"])
def test_smoothness_regulariser_off_is_the_plain_learner_and_on_changes_only_the_actor_update(algo, monkeypatch):
    """With both weights 0 the learner trains exactly as SB3's / sb3-contrib's class does; with a weight it
    trains otherwise, and its hooks do not outlive ``train`` (the instances' methods are the classes' again)."""
    from sb3_contrib import TQC
    from stable_baselines3 import SAC

    from train.algos import ClosedFormQuantileLossMixin

    # TQC with its critic loss in closed form and nothing else (that loss against sb3-contrib's: the test below)
    plain_cls = {"sac": SAC, "tqc": type("ClosedFormTQC", (ClosedFormQuantileLossMixin, TQC), {})}[algo]
    runs = {}
    for name, overrides in (("off", {}), ("on", {"smooth_temporal": 1.0, "smooth_spatial": 1.0})):
        torch.manual_seed(0)
        model = _tiny_off_policy(algo, **overrides)
        model.learn(400)
        assert "sample" not in vars(model.replay_buffer) and "step" not in vars(model.actor.optimizer)
        runs[name] = _actor_state(model)
    _build_with(monkeypatch, algo, plain_cls)
    torch.manual_seed(0)
    plain = _tiny_off_policy(algo)
    assert type(plain) is plain_cls
    plain.learn(400)
    for k, v in _actor_state(plain).items():
        assert torch.equal(v, runs["off"][k]), k
    assert any(not torch.equal(v, runs["on"][k]) for k, v in runs["off"].items())


def test_closed_form_quantile_loss_is_sb3_contribs():
    """TQC's critic loss in closed form has sb3-contrib's value and gradient, at Huber's kink and sign changes
    included (ties and |delta| > 1); the calls outside TQC's case are sb3-contrib's own."""
    from sb3_contrib.common.utils import quantile_huber_loss as reference

    from train.quantile_loss import quantile_huber_loss

    gen = torch.Generator().manual_seed(0)
    current = (3 * torch.randn(64, 2, 5, generator=gen)).requires_grad_()
    target = 3 * torch.randn(64, 1, 8, generator=gen)
    target[:, 0, :5] = current.detach()[:, 0, :]  # ties: delta = 0
    expected = reference(current, target, sum_over_quantiles=False)
    (expected_grad,) = torch.autograd.grad(expected, current)
    value = quantile_huber_loss(current, target, sum_over_quantiles=False)
    (grad,) = torch.autograd.grad(value, current)
    assert value.item() == pytest.approx(expected.item(), rel=1e-6)
    assert torch.allclose(grad, expected_grad, rtol=1e-5, atol=1e-10)
    summed = quantile_huber_loss(current, target, sum_over_quantiles=True)
    assert torch.equal(summed, reference(current, target, sum_over_quantiles=True))


def test_tqc_trains_as_sb3_contrib_with_the_closed_form_loss(monkeypatch):
    """The same seed and steps give sb3-contrib's TQC to rounding, and TQC's module has its own loss again after
    ``train``."""
    import sb3_contrib.common.utils
    import sb3_contrib.tqc.tqc
    from sb3_contrib import TQC

    import train.quantile_loss

    closed_form, calls = train.quantile_loss.quantile_huber_loss, []

    def counted(*args, **kwargs):
        calls.append(1)
        return closed_form(*args, **kwargs)

    monkeypatch.setattr(train.quantile_loss, "quantile_huber_loss", counted)
    def trained() -> tuple[object, dict]:
        torch.manual_seed(0)
        model = _tiny_off_policy("tqc")
        model.learn(400)
        assert sb3_contrib.tqc.tqc.quantile_huber_loss is sb3_contrib.common.utils.quantile_huber_loss
        return model, {**model.actor.state_dict(), **{f"q.{k}": v for k, v in model.critic.state_dict().items()}}

    _, closed_form_state = trained()
    assert calls  # its updates went through the closed form
    _build_with(monkeypatch, "tqc", TQC)
    model, reference_state = trained()
    assert type(model) is TQC
    for k, v in reference_state.items():
        assert torch.allclose(closed_form_state[k], v, rtol=1e-4, atol=1e-5), k


def test_spatial_smoothness_flattens_the_actor():
    """A heavy spatial weight makes a steep deterministic actor insensitive to its features: from the same steep
    start (random output weights), after the same training, its mean squared change under feature noise is far
    below the unregularised actor's, on the states it was trained on."""
    sensitivity = {}
    for weight in (0.0, 100.0):
        torch.manual_seed(0)
        model = _tiny_off_policy("sac", smooth_spatial=weight, learning_rate=3e-3)
        with torch.no_grad():
            model.actor.mu.weight.normal_(0.0, 3.0, generator=torch.Generator().manual_seed(2))
        model.learn(1200)
        obs = torch.as_tensor(model.replay_buffer.observations[:model.replay_buffer.pos].reshape(-1, FEATURE_DIM))
        noise = 0.05 * torch.randn(obs.shape, generator=torch.Generator().manual_seed(1))
        with torch.no_grad():
            mu, mu_noisy = model.actor(obs, deterministic=True), model.actor(obs + noise, deterministic=True)
        sensitivity[weight] = float(((mu - mu_noisy) ** 2).sum(1).mean())
    assert sensitivity[0.0] > 0 and sensitivity[100.0] < 0.5 * sensitivity[0.0], sensitivity


@pytest.mark.parametrize("algo", ["sac", "tqc"])
def test_critic_warmup_trains_the_critics_only_then_the_actor(algo):
    """During ``critic_warmup`` RL steps the critics move and the actor, its optimiser's state and the entropy
    coefficient do not (CAPS on as well, whose hook wraps the actor's optimiser); past it the actor trains."""
    torch.manual_seed(0)
    model = _tiny_off_policy(algo, critic_warmup=400, smooth_temporal=1.0)
    actor0, critic0 = _actor_state(model), {k: v.clone() for k, v in model.critic.state_dict().items()}
    ent0 = model.log_ent_coef.detach().clone()
    model.learn(400)
    assert model.num_timesteps == 400 and model.replay_buffer.pos > model.learning_starts
    assert all(torch.equal(v, actor0[k]) for k, v in _actor_state(model).items())
    assert torch.equal(model.log_ent_coef.detach(), ent0) and not model.actor.optimizer.state
    assert any(not torch.equal(v, critic0[k]) for k, v in model.critic.state_dict().items())
    model.learn(200, reset_num_timesteps=False)
    assert any(not torch.equal(v, actor0[k]) for k, v in _actor_state(model).items())
    assert not torch.equal(model.log_ent_coef.detach(), ent0)


@pytest.mark.parametrize("algo", ["sac", "tqc"])
def test_n_step_model_reloads_with_its_n_step_buffer_and_no_warning(algo, tmp_path):
    """A saved n-step learner loads with its ``NStepReplayBuffer`` and ``n_steps``, and without SB3's warning that
    ``n_steps`` is ignored (which it is not)."""
    import warnings

    from stable_baselines3.common.buffers import NStepReplayBuffer

    model = _tiny_off_policy(algo, n_steps=3)
    assert isinstance(model.replay_buffer, NStepReplayBuffer) and model.replay_buffer.n_steps == 3
    model.save(tmp_path / "m.zip")
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message="`n_steps=")
        loaded = ALGORITHMS[algo].load(tmp_path / "m.zip", device="cpu")
    assert isinstance(loaded.replay_buffer, NStepReplayBuffer) and loaded.replay_buffer.n_steps == 3


def test_bad_smoothness_weight_is_refused():
    with pytest.raises(ValueError, match="smooth_temporal must be a finite number >= 0"):
        _tiny_off_policy("sac", smooth_temporal=-1.0)
    with pytest.raises(ValueError, match="critic_warmup must be an integer >= 0"):
        _tiny_off_policy("sac", critic_warmup=-5)


def test_resume_continues_step_count(tmp_path):
    out = tmp_path / "run"
    main(cli("sac", out, 800))
    first = json.loads((out / "config.json").read_text())
    main(cli("sac", out, 1600, "--resume"))
    cfg = json.loads((out / "config.json").read_text())
    assert len(cfg["segments"]) == 2
    assert cfg["segments"][1]["start_timesteps"] == first["num_timesteps"]
    assert cfg["num_timesteps"] >= 1600
    model = ALGORITHMS["sac"].load(out / "model.zip", device="cpu")
    assert model.num_timesteps == cfg["num_timesteps"]
    assert (out / "logs" / "run_2" / "progress.csv").exists()
    steps = [int(float(r.split(",")[0])) for r in (out / "eval_metrics.csv").read_text().splitlines()[1:]]
    assert steps == sorted(steps) and steps[0] == 0 and steps[-1] > first["num_timesteps"]


def test_conditions_put_training_and_validation_under_an_ocean_tier(tmp_path, monkeypatch):
    """``--conditions TIER``: both environments are the scenario's references under the tier's conditions, and the
    run's config and exported policy record it (a run without it has none)."""
    import train.cli as train_cli

    built = []
    real = train_cli._environments

    def spy(config):
        train_env, eval_env = real(config)
        built.extend([train_env.venv.scenario, eval_env.venv.scenario])
        return train_env, eval_env

    monkeypatch.setattr(train_cli, "_environments", spy)
    out = tmp_path / "nav"
    main(cli("ppo", out, 400, "--scenario", "suite-mixed", "--conditions", "ocean-nav"))
    assert [(sc.name, sc.conditions.name) for sc in built] == [("suite-mixed", "ocean-nav")] * 2
    assert json.loads((out / "config.json").read_text())["conditions"] == "ocean-nav"
    assert json.loads((out / "policy_final.json").read_text())["conditions"] == "ocean-nav"
    built.clear()
    main(cli("ppo", tmp_path / "clean", 400))
    assert [sc.conditions for sc in built] == [None, None]


def test_init_from_starts_a_new_run_at_a_saved_policy(tmp_path, cli_error):
    """``--init-from``: a new run (step 0, its own objective) whose policy is the saved model's, recorded in its
    config; its shipped validation curve continues the first run's, through a chain of such runs; another network
    shape is refused, naming it."""
    from train.cli import _environments, _model, _new_config
    from train.ship import validation_curve

    first = tmp_path / "first"
    main(cli("ppo", first, 400, "--checkpoint-freq", "0"))
    source = ALGORITHMS["ppo"].load(first / "model.zip", device="cpu")
    second = tmp_path / "second"
    argv = cli("ppo", second, 400, "--init-from", str(first / "model.zip"), "--checkpoint-freq", "0",
               "--log-weight", "1")
    config = _new_config(build_parser().parse_args(argv), None)
    assert config["init_from"] == {"model": str((first / "model.zip").resolve()),
                                   "num_timesteps": source.num_timesteps, "run": str(first.resolve())}
    model = _model(config, _environments(config)[0], None)
    obs = features(dim=model.observation_space.shape[0])
    assert np.array_equal(model.predict(obs, deterministic=True)[0], source.predict(obs, deterministic=True)[0])
    assert model.num_timesteps == 0
    main(argv)
    before, after = validation_curve(first), validation_curve(second)
    n = len(before["timesteps"])
    own_steps = json.loads((second / "config.json").read_text())["num_timesteps"]
    assert after["timesteps"][:n] == before["timesteps"] and after["timesteps"][-1] == source.num_timesteps + own_steps
    assert np.all(np.diff(after["timesteps"]) > 0)
    third = tmp_path / "third"  # a chain: the third run starts at the second's final model
    main(cli("ppo", third, 400, "--init-from", str(second / "model.zip"), "--checkpoint-freq", "0"))
    chained = validation_curve(third)
    own_third = json.loads((third / "config.json").read_text())["num_timesteps"]
    assert chained["timesteps"][:len(after["timesteps"])] == after["timesteps"]
    assert chained["timesteps"][-1] == source.num_timesteps + own_steps + own_third
    wide = cli("ppo", tmp_path / "wide", 100, "--init-from", str(first / "model.zip"), "--eval-freq", "0")
    wide[wide.index('net_arch={"pi": [16], "vf": [16]}')] = 'net_arch={"pi": [32], "vf": [16]}'
    status, line = cli_error(main, wide)
    assert status == 2 and "its net_arch is {'pi': [16], 'vf': [16]}, this run's is {'pi': [32], 'vf': [16]}" in line
    status, line = cli_error(main, cli("ppo", tmp_path / "none", 100, "--init-from", str(tmp_path / "no.zip")))
    assert status == 2 and "--init-from must name a saved SB3 model" in line


def test_init_from_carries_the_learned_entropy_coefficient_of_sac_and_tqc(tmp_path):
    """SAC/TQC keep their learned entropy coefficient outside the policy: ``--init-from`` copies it too (a restart
    at the initial 0.1 undoes a trained policy), and a fixed-coefficient run is left as it is."""
    from train.cli import _environments, _model, _new_config

    first = tmp_path / "first"
    main(cli("sac", first, 400, "--checkpoint-freq", "0", "--eval-freq", "0"))
    source = ALGORITHMS["sac"].load(first / "model.zip", device="cpu")
    with torch.no_grad():
        source.log_ent_coef.fill_(-6.5)
    source.save(first / "trained.zip")
    argv = cli("sac", tmp_path / "second", 400, "--init-from", str(first / "trained.zip"), "--eval-freq", "0")
    config = _new_config(build_parser().parse_args(argv), None)
    model = _model(config, _environments(config)[0], None)
    assert float(model.log_ent_coef.detach()) == pytest.approx(-6.5)
    fresh = _model(_new_config(build_parser().parse_args(cli("sac", tmp_path / "third", 400)), None),
                   _environments(config)[0], None)
    assert float(fresh.log_ent_coef.detach()) == pytest.approx(np.log(0.1))


def test_output_dir_not_overwritten(tmp_path, cli_error):
    out = tmp_path / "run"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    assert cli_error(main, cli("sac", out, 400)) == (2, f"python -m train: error: results directory {str(out)!r} "
                                                       "exists; pass --overwrite to replace it")
    # not a run directory (no config.json): refused even with --overwrite
    status, line = cli_error(main, cli("ppo", out, 200, "--overwrite"))
    assert status == 2 and "holds no config.json" in line and (out / "keep.txt").exists()
    status, line = cli_error(main, cli("sac", tmp_path / "missing", 400, "--resume"))
    assert status == 2 and "config.json not found" in line
    run_dir = tmp_path / "ppo"
    main(cli("ppo", run_dir, 200, "--eval-freq", "0", "--checkpoint-freq", "0"))
    (run_dir / "old.txt").write_text("from the first run")
    main(cli("ppo", run_dir, 200, "--overwrite", "--eval-freq", "0", "--checkpoint-freq", "0"))
    assert (run_dir / "model.zip").exists() and not (run_dir / "old.txt").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no partial directory left


@pytest.mark.parametrize(("args", "message"), [
    (["--scenario", "nope"], "argument --scenario: unknown scenario 'nope'; valid names: ['field'"),
    (["--n-envs", "0"], "argument --n-envs: must be an integer >= 1, got 0"),
    (["--steps", "-5"], "argument --steps: must be an integer >= 1, got -5"),
    (["--seed", "-1"], "argument --seed: must be an integer >= 0, got -1"),
    (["--train-duration", "nan"], "argument --train-duration: must be finite and > 0, got nan"),
    (["--hp", "learning_rate"], "--hp expects KEY=VALUE, got 'learning_rate'"),
    (["--hp", "bogus=1"], "unknown ppo hyper-parameter 'bogus'"),
    (["--n-eval", "1000"], "--n-eval must be at most 100"),
])
def test_bad_arguments_end_with_one_line_and_status_2_leaving_nothing(tmp_path, cli_error, args, message):
    out = tmp_path / "run"
    status, line = cli_error(main, ["--algo", "ppo", "--steps", "100", "--out", str(out), "--no-progress", *args])
    assert status == 2 and message in line
    assert list(tmp_path.iterdir()) == []  # no output directory, not even an empty one


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_from_scratch_run_exports_a_numpy_policy(algo, tmp_path):
    """``--base none``: no base controller; the exported actor is the whole policy (named after the algorithm)."""
    from rov_gym.vector_env import ROVTrackVectorEnv

    out = tmp_path / algo
    argv = cli(algo, out, 400, "--base", "none", "--eval-freq", "0", "--checkpoint-freq", "0")
    config, model = run(build_parser().parse_args(argv), argv)
    assert config["base"] == "none" and config["residual"]["base_state"] is False
    env = ROVTrackVectorEnv(2, scenario="field", duration=0.2)
    policy = ResidualPolicy.load(out / "policy_final.json", env)
    assert policy.name == algo.upper() and isinstance(policy.actor, NumpyActor)
    obs, _ = env.reset(seed=[0, 1])
    a, _ = policy.predict(obs)
    feats = residual_features(obs, np.zeros((2, 6)), np.zeros((2, 6)), policy.config)
    expected, _ = model.predict(feats, deterministic=True)
    assert np.allclose(a, np.clip(expected, -1, 1), atol=1e-5) and np.abs(a).max() > 0


def test_start_leakage_starts_the_policy_at_m4_with_that_leakage_and_nothing_else():
    """``--start-leakage``: the fresh PPO's deterministic action maps to exactly the added leakage asked for (the
    other multipliers identity, no wrench residual); the zero action stays M4 (the map is unchanged)."""
    from agents.residual_features import modulation_multipliers
    from train.cli import initial_action, residual_config

    args = build_parser().parse_args(["--out", "x", "--authority", "0.5", "0.5", "0.5", "0", "0", "0",
                                      "--modulation", "gamma", "leakage", "surface", "reaching",
                                      "--start-leakage", "1", "1", "1", "0", "0", "0"])
    residual, _ = residual_config(args)
    start = initial_action(residual, args.start_leakage)
    wrench, modulation = residual.split(start[None])
    assert np.array_equal(wrench, np.zeros((1, 6)))
    mult = modulation_multipliers(modulation, residual)[0]
    identity = modulation_multipliers(np.zeros_like(modulation), residual)[0]
    np.testing.assert_allclose(mult[1], [1, 1, 1, 0, 0, 0])  # row "leakage"
    np.testing.assert_array_equal(np.delete(mult, 1, axis=0), np.delete(identity, 1, axis=0))
    env = make_train_env(2, residual, train_duration=0.5)
    hp = hyperparameters("ppo", {"net_arch": {"pi": [16], "vf": [16]}}, n_envs=2)
    model = build_model("ppo", env, hp, seed=0, start_action=start)
    action, _ = model.predict(features(dim=model.observation_space.shape[0]), deterministic=True)
    np.testing.assert_allclose(action, np.broadcast_to(start, action.shape), atol=1e-7)


@pytest.mark.parametrize(("extra", "message"), [
    (["--start-leakage", "1"], "--start-leakage needs --modulation with 'leakage'"),
    (["--modulation", "leakage", "--start-leakage", "3"], "--start-leakage must lie in [0, leakage_max = 2]"),
    (["--modulation", "leakage", "--start-leakage", "1", "1"], "--start-leakage takes 1 or 6 values, got 2"),
])
def test_bad_start_leakage_is_refused(tmp_path, cli_error, extra, message):
    status, line = cli_error(main, ["--steps", "100", "--out", str(tmp_path / "run"), "--no-progress", *extra])
    assert status == 2 and message in line
    assert list(tmp_path.iterdir()) == []


def test_m4_line_of_the_learning_curves_is_the_training_validation_of_the_zero_action():
    """The figure's M4 level (``evaluate.studies.learned.base_on_validation``, through the evaluation runner) is
    what the training validation measures for the zero action on M4 (M4 exactly) on the same episodes."""
    from evaluate.studies.learned import CURVE_METRICS, base_on_validation
    from rov_gym import get_scenario
    from train.envs import make_eval_env

    seeds = list(get_scenario("field").validation_seeds[:2])
    env = make_eval_env(2, ResidualConfig(**TRAIN_RESIDUAL), duration=12.0)
    env.reset()
    metrics: dict[int, dict] = {}
    while len(metrics) < 2:
        _, _, done, infos = env.step(np.zeros((2, env.action_space.shape[0]), dtype=np.float32))
        for i in np.flatnonzero(done):
            metrics.setdefault(int(i), infos[i]["episode_metrics"])
    m4 = base_on_validation("field", seeds, duration=12.0)
    for key, _ in CURVE_METRICS:  # the runner's effort leaves out the last step's interval (zero-order hold)
        assert m4[key] == pytest.approx(np.mean([metrics[i][key] for i in (0, 1)]),
                                        rel=1e-3 if key == "effort" else 1e-9), key


@pytest.mark.parametrize("algo", ["sac", "tqc"])
def test_n_steps_gives_the_critics_n_step_targets_beside_caps(algo):
    """``n_steps`` > 1 reaches SB3's ``NStepReplayBuffer``: a sampled transition's discount is ``gamma**n``, or
    ``gamma**k`` (k < n) where its episode ends after k steps; the learner trains with the CAPS hook on."""
    from stable_baselines3.common.buffers import NStepReplayBuffer

    model = _tiny_off_policy(algo, n_steps=3, gamma=0.9, smooth_temporal=1.0)
    assert isinstance(model.replay_buffer, NStepReplayBuffer) and model.replay_buffer.n_steps == 3
    model.learn(200)
    discounts = model.replay_buffer.sample(256).discounts.numpy().ravel()
    assert np.all(np.isclose(discounts[:, None], 0.9 ** np.arange(1, 4)).any(axis=1))
    assert np.mean(np.isclose(discounts, 0.9**3)) > 0.5
    assert not isinstance(_tiny_off_policy(algo).replay_buffer, NStepReplayBuffer)  # the default: 1-step
