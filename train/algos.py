"""SB3 algorithms for the residual on M4 and for policies from scratch: default hyper-parameters, zero start.

Defaults, sized for the batched residual env with hundreds of environments (``python -m train`` runs 256 on
``field``; one RL step = ``hold`` x 10 ms = 50 ms; a 40 s episode is 800 RL steps):

* **PPO** (the default): ``n_steps 100`` per env (25,600 transitions per update with 256 envs: 5 s of every episode,
  the environments run synchronised; a whole-episode rollout of 400 gave only ~30 updates in 3 M steps),
  ``batch 6400``, ``n_epochs 5``,
  ``lr 3e-4``, ``gamma 0.99``, ``gae_lambda 0.95``, ``clip 0.2``, no entropy bonus, ``max_grad_norm 0.5``, state-
  independent ``log_std`` starting at -1.6, policy ``[128, 128]`` and value ``[256, 256]``, Tanh; generalised
  state-dependent exploration (``use_sde``, noise drawn once per rollout with ``sde_sample_freq -1``) is an option.
  ``python -m train``'s shipped commands override some of these (recorded in each run's ``config.json``).
* **SAC**: ``lr 3e-4``, replay buffer 1M, ``batch 1024``, ``tau 0.005``, ``gamma 0.98``, ``learning_starts 10000``,
  one training call per vector step with ``gradient_steps = n_envs // 32`` (one update of 1024 per 32 transitions:
  on a 2-core CPU an update costs milliseconds, so fewer, larger batches keep the learner near the env's speed),
  entropy coefficient auto-tuned from 0.1, actor and critics ``[128, 128]``, ReLU; the actor's log-std head
  starts at -1.
* **TQC** (sb3-contrib's truncated quantile critics): SAC's defaults, with 2 critics of 25 quantiles each and the
  top 2 quantiles of each net dropped from the target (sb3-contrib's defaults), which curbs the critic's
  overestimation. Its critic loss has its gradient in closed form (:mod:`train.quantile_loss`: sb3-contrib's
  value and gradient at a third of the loss's cost).
* **Smoothness (SAC and TQC)**: ``smooth_temporal`` and ``smooth_spatial`` (default 0: off) add Mysore et al.'s
  CAPS regularisers (ICRA 2021) to the actor's loss in every gradient step,
  ``smooth_temporal ||mu(s) - mu(s')||^2 + smooth_spatial ||mu(s) - mu(s + smooth_sigma n)||^2`` (batch means;
  ``mu`` the deterministic squashed action, ``s'`` the replayed next observation, ``n`` standard normal): a
  deterministic actor from scratch otherwise learns a gain so high that its action flips sign every other RL
  step (:class:`SmoothnessMixin`).
* **Multi-step targets and coherent exploration (SAC and TQC)**: ``n_steps`` (default 1) is SB3's n-step
  return for the critics' target (its ``NStepReplayBuffer``); ``use_sde`` (default off) is SB3's generalised
  state-dependent exploration (gSDE): the exploration noise a function of the features, not drawn per action.
* **Critic warm-up (SAC and TQC)**: ``critic_warmup`` (default 0: off) RL steps during which only the critics
  learn; the actor and the entropy coefficient stay as they are (:class:`CriticWarmupMixin`). For a stage started
  ``--init-from`` with another hold or discount: the copied critics are calibrated to the old one, and an actor
  following them from the first update undoes the copied policy.
* **TD3**: ``lr 3e-4``, replay 300k, ``batch 512``, ``tau 0.005``, ``gamma 0.98``, ``learning_starts 5000``,
  Gaussian exploration noise ``sigma 0.1``, target policy noise 0.1 clipped at 0.3, ``policy_delay 2``,
  ``gradient_steps = n_envs // 32``, actor and critics ``[128, 128]``.

:func:`zero_init_actor` zeroes the actor's output layer so that the deterministic residual is exactly zero at
the start (training starts at M4): SAC's mean head (weights and bias; the log-std head keeps only a bias),
TD3's last linear layer (and its target copy), PPO's action-mean net; TQC's actor is SAC's.
"""

from __future__ import annotations

import copy
import math
import warnings
from typing import Any

import numpy as np
import torch as th
from sb3_contrib import TQC
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import NStepReplayBuffer
from stable_baselines3.common.noise import NormalActionNoise


class SmoothnessMixin:
    """CAPS smoothness regularisers for the actor of a squashed-Gaussian off-policy learner (module docstring).

    SB3's ``train`` samples a batch, updates the critic and then the actor; while it runs, this mixin remembers
    each sampled batch and adds the regularisers' gradient to the actor's just before its optimiser steps, so the
    actor descends ``actor_loss + regularisers`` with the batch of the same gradient step. The hooks are
    attributes of the instances for the duration of :meth:`train` only (nothing of them is saved).
    """

    def __init__(self, *args: Any, smooth_temporal: float = 0.0, smooth_spatial: float = 0.0,
                 smooth_sigma: float = 0.05, **kwargs: Any) -> None:
        for name, value in (("smooth_temporal", smooth_temporal), ("smooth_spatial", smooth_spatial),
                            ("smooth_sigma", smooth_sigma)):
            if not (float(value) >= 0.0 and math.isfinite(float(value))):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        self.smooth_temporal, self.smooth_spatial = float(smooth_temporal), float(smooth_spatial)
        self.smooth_sigma = float(smooth_sigma)
        super().__init__(*args, **kwargs)

    def smoothness_loss(self, observations: th.Tensor, next_observations: th.Tensor) -> th.Tensor:
        """The weighted regularisers on a batch (a scalar tensor with the actor's graph)."""
        actor = self.actor
        mu = actor(observations, deterministic=True)
        loss = th.zeros((), device=mu.device)
        if self.smooth_temporal > 0:
            mu_next = actor(next_observations, deterministic=True)
            loss = loss + self.smooth_temporal * ((mu - mu_next) ** 2).sum(1).mean()
        if self.smooth_spatial > 0:
            noisy = observations + self.smooth_sigma * th.randn_like(observations)
            loss = loss + self.smooth_spatial * ((mu - actor(noisy, deterministic=True)) ** 2).sum(1).mean()
        return loss

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        if self.smooth_temporal <= 0 and self.smooth_spatial <= 0:
            super().train(gradient_steps, batch_size)
            return
        buffer, optimizer = self.replay_buffer, self.actor.optimizer
        sample, step = buffer.sample, optimizer.step
        batch: list[Any] = []
        losses: list[float] = []

        def remembered_sample(*args: Any, **kwargs: Any) -> Any:
            batch[:] = [sample(*args, **kwargs)]
            return batch[0]

        def regularised_step(*args: Any, **kwargs: Any) -> Any:
            loss = self.smoothness_loss(batch[0].observations, batch[0].next_observations)
            loss.backward()
            losses.append(loss.item())
            return step(*args, **kwargs)

        buffer.sample, optimizer.step = remembered_sample, regularised_step
        try:
            super().train(gradient_steps, batch_size)
        finally:
            del buffer.sample, optimizer.step  # the instance attributes: the class's methods again
        self.logger.record("train/smoothness_loss", float(np.mean(losses)) if losses else 0.0)


class CriticWarmupMixin:
    """Critic-only training for the first ``critic_warmup`` RL steps of a squashed-Gaussian off-policy learner.

    While ``num_timesteps <= critic_warmup`` (the RL steps collected so far), each :meth:`train` call runs SB3's
    updates and then puts back the actor's weights, its optimiser's state, the entropy coefficient and its
    optimiser's state as they were before the call: the critics (and their targets) learn the current policy's
    values, the policy does not move. The restore is independent of any other hook on the optimisers (such as
    :class:`SmoothnessMixin`'s).
    """

    def __init__(self, *args: Any, critic_warmup: int = 0, **kwargs: Any) -> None:
        if not (isinstance(critic_warmup, (int, np.integer)) and critic_warmup >= 0):
            raise ValueError(f"critic_warmup must be an integer >= 0 (RL steps), got {critic_warmup!r}")
        self.critic_warmup = int(critic_warmup)
        super().__init__(*args, **kwargs)

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        warming = self.num_timesteps <= self.critic_warmup
        if self.critic_warmup > 0:  # 1 while the actor is held, 0 after: a row is not left showing a stale 1
            self.logger.record("train/critic_warmup", float(warming))
        if not warming:
            super().train(gradient_steps, batch_size)
            return
        owners: list[Any] = [self.actor, self.actor.optimizer]
        if self.ent_coef_optimizer is not None:
            owners.append(self.ent_coef_optimizer)
        states = [copy.deepcopy(owner.state_dict()) for owner in owners]
        log_ent_coef = self.log_ent_coef.detach().clone() if self.ent_coef_optimizer is not None else None
        super().train(gradient_steps, batch_size)
        with th.no_grad():
            for owner, state in zip(owners, states, strict=True):
                owner.load_state_dict(state)
            if log_ent_coef is not None:
                self.log_ent_coef.copy_(log_ent_coef)


class NStepReloadMixin:
    """Silences SB3's n-step warning where it is wrong: a reloaded n-step model.

    ``load`` restores ``replay_buffer_class`` (``NStepReplayBuffer``) and its ``replay_buffer_kwargs`` (``n_steps``,
    ``gamma``) before ``_setup_model``, which then warns that ``n_steps`` is ignored, though the restored buffer
    applies it. A buffer class chosen by the caller without ``n_steps`` in its kwargs still gets the warning.
    """

    def _setup_model(self) -> None:
        reloaded = (self.replay_buffer_class is NStepReplayBuffer
                    and (self.replay_buffer_kwargs or {}).get("n_steps") == self.n_steps)
        with warnings.catch_warnings():
            if reloaded:
                warnings.filterwarnings("ignore", message=r"`n_steps=\d+` is ignored", category=UserWarning)
            super()._setup_model()


class ClosedFormQuantileLossMixin:
    """TQC's critic loss through :func:`train.quantile_loss.quantile_huber_loss`: sb3-contrib's value and gradient,
    with the gradient in closed form. sb3-contrib's ``TQC.train`` calls its module's ``quantile_huber_loss``; this
    mixin points that name at the closed form for the duration of :meth:`train` only."""

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        import sb3_contrib.tqc.tqc as tqc_module

        from train.quantile_loss import quantile_huber_loss

        reference = tqc_module.quantile_huber_loss
        tqc_module.quantile_huber_loss = quantile_huber_loss
        try:
            super().train(gradient_steps, batch_size)
        finally:
            tqc_module.quantile_huber_loss = reference


class SmoothSAC(NStepReloadMixin, CriticWarmupMixin, SmoothnessMixin, SAC):
    """SB3's SAC with the :class:`SmoothnessMixin` regularisers and :class:`CriticWarmupMixin` (both off by
    default: SAC exactly)."""


class SmoothTQC(NStepReloadMixin, CriticWarmupMixin, SmoothnessMixin, ClosedFormQuantileLossMixin, TQC):
    """sb3-contrib's TQC with the :class:`SmoothnessMixin` regularisers and :class:`CriticWarmupMixin` (both off
    by default: TQC exactly) and its critic loss in closed form (:class:`ClosedFormQuantileLossMixin`)."""


ALGORITHMS: dict[str, type[BaseAlgorithm]] = {"sac": SmoothSAC, "td3": TD3, "ppo": PPO, "tqc": SmoothTQC}
OFF_POLICY = ("sac", "td3", "tqc")


def algorithm_name(model: BaseAlgorithm) -> str:
    """The :data:`ALGORITHMS` name of ``model`` (an instance of its class, or of the SB3 class it extends)."""
    for name, cls in ALGORITHMS.items():
        if isinstance(model, cls) or type(model) in cls.__bases__:
            return name
    return type(model).__name__.lower()
#: The learners whose actor is a tanh-squashed Gaussian (mean head ``mu``, log-std head ``log_std``).
SQUASHED_GAUSSIAN: tuple[type[BaseAlgorithm], ...] = (SAC, TQC)

#: Default hyper-parameters per algorithm (JSON-friendly; see the module docstring). ``gradient_steps`` of
#: ``None`` means ``max(1, n_envs // 4)``; ``net_arch`` and ``activation`` go to ``policy_kwargs``.
_SAC_DEFAULTS: dict[str, Any] = {
    "learning_rate": 3e-4, "buffer_size": 1_000_000, "learning_starts": 10_000, "batch_size": 1024, "tau": 0.005,
    "gamma": 0.98, "train_freq": 1, "gradient_steps": None, "ent_coef": "auto_0.1", "target_entropy": "auto",
    "smooth_temporal": 0.0, "smooth_spatial": 0.0, "smooth_sigma": 0.05, "critic_warmup": 0, "n_steps": 1,
    "use_sde": False,
    "net_arch": {"pi": [128, 128], "qf": [128, 128]}, "activation": "relu", "init_log_std": -1.0,
}
DEFAULTS: dict[str, dict[str, Any]] = {
    "sac": _SAC_DEFAULTS,
    # TQC is SAC with truncated quantile critics: SAC's defaults and sb3-contrib's quantile settings
    "tqc": {**copy.deepcopy(_SAC_DEFAULTS), "top_quantiles_to_drop_per_net": 2, "n_quantiles": 25, "n_critics": 2},
    "td3": {
        "learning_rate": 3e-4, "buffer_size": 300_000, "learning_starts": 5_000, "batch_size": 512, "tau": 0.005,
        "gamma": 0.98, "train_freq": 1, "gradient_steps": None, "policy_delay": 2, "target_policy_noise": 0.1,
        "target_noise_clip": 0.3, "action_noise_sigma": 0.1,
        "net_arch": {"pi": [128, 128], "qf": [128, 128]}, "activation": "relu",
    },
    "ppo": {
        "learning_rate": 3e-4, "n_steps": 100, "batch_size": 6400, "n_epochs": 5, "gamma": 0.99, "gae_lambda": 0.95,
        "clip_range": 0.2, "ent_coef": 0.0, "vf_coef": 0.5, "max_grad_norm": 0.5,
        "net_arch": {"pi": [128, 128], "vf": [256, 256]}, "activation": "tanh", "log_std_init": -1.6,
        "use_sde": False, "sde_sample_freq": -1,
    },
}

#: Off-policy learners take ``n_envs // GRADIENT_STEP_DIVISOR`` gradient steps per vector step (``gradient_steps``
#: None): one update per 32 transitions, with batches of 1024, keeps SAC near the env's speed on 2 cores.
GRADIENT_STEP_DIVISOR = 32

ACTIVATIONS = {"relu": th.nn.ReLU, "tanh": th.nn.Tanh, "elu": th.nn.ELU}


def hyperparameters(algo: str, overrides: dict[str, Any] | None = None, n_envs: int = 1) -> dict[str, Any]:
    """The defaults of ``algo`` with ``overrides`` applied (unknown keys raise), ``gradient_steps`` resolved."""
    algo = algo.lower()
    if algo not in DEFAULTS:
        raise ValueError(f"algo must be one of {sorted(DEFAULTS)}, got {algo!r}")
    hp = copy.deepcopy(DEFAULTS[algo])
    for k, v in (overrides or {}).items():
        if k not in hp:
            raise ValueError(f"unknown {algo} hyper-parameter {k!r}; valid: {sorted(hp)}")
        hp[k] = v
    if "gradient_steps" in hp and hp["gradient_steps"] is None:
        hp["gradient_steps"] = max(1, n_envs // GRADIENT_STEP_DIVISOR)
    return hp


def build_model(algo: str, env: Any, hp: dict[str, Any], *, seed: int | None = None, verbose: int = 0,
                device: str = "cpu", start_action: Any = None) -> BaseAlgorithm:
    """A fresh SB3 model on ``env`` with hyper-parameters ``hp`` (from :func:`hyperparameters`), zero-initialised
    (with ``start_action``, PPO's deterministic action starts there instead: :func:`zero_init_actor`)."""
    algo = algo.lower()
    hp = dict(hp)
    net_arch = hp.pop("net_arch")
    activation = ACTIVATIONS[hp.pop("activation")]
    policy_kwargs: dict[str, Any] = {"net_arch": net_arch, "activation_fn": activation}
    init_log_std = hp.pop("init_log_std", None)
    if algo == "ppo":
        policy_kwargs["log_std_init"] = hp.pop("log_std_init")
    if algo == "tqc":
        policy_kwargs["n_quantiles"] = hp.pop("n_quantiles")
        policy_kwargs["n_critics"] = hp.pop("n_critics")
    if algo == "td3":
        sigma = hp.pop("action_noise_sigma")
        n_act = env.action_space.shape[0]
        hp["action_noise"] = NormalActionNoise(np.zeros(n_act), sigma * np.ones(n_act)) if sigma > 0 else None
    model = ALGORITHMS[algo]("MlpPolicy", env, policy_kwargs=policy_kwargs, seed=seed, verbose=verbose,
                             device=device, **hp)
    zero_init_actor(model, init_log_std=init_log_std, start_action=start_action)
    return model


@th.no_grad()
def zero_init_actor(model: BaseAlgorithm, init_log_std: float | None = None, start_action: Any = None) -> None:
    """Zero the actor's output layer so that the deterministic residual is exactly 0 (see module docstring);
    ``start_action`` (PPO only, ``(action_dim,)`` in ``[-1, 1]``): the output bias, so that the deterministic action
    is that constant at the start (the action-mean net's weights stay zero)."""
    if start_action is not None and not isinstance(model, PPO):
        raise ValueError(f"start_action is implemented for PPO only, got {type(model).__name__}")
    policy = model.policy
    if isinstance(model, SQUASHED_GAUSSIAN):
        actor = policy.actor
        mu = actor.mu[0] if isinstance(actor.mu, th.nn.Sequential) else actor.mu
        mu.weight.zero_()
        mu.bias.zero_()
        if init_log_std is not None and isinstance(actor.log_std, th.nn.Linear):
            actor.log_std.weight.zero_()
            actor.log_std.bias.fill_(float(init_log_std))
    elif isinstance(model, TD3):
        last = [m for m in policy.actor.mu if isinstance(m, th.nn.Linear)][-1]
        last.weight.zero_()
        last.bias.zero_()
        policy.actor_target.load_state_dict(policy.actor.state_dict())
    elif isinstance(model, PPO):
        policy.action_net.weight.zero_()
        policy.action_net.bias.zero_()
        if start_action is not None:
            bias = th.as_tensor(start_action, dtype=policy.action_net.bias.dtype)
            if bias.shape != policy.action_net.bias.shape:
                raise ValueError(f"start_action must have shape {tuple(policy.action_net.bias.shape)} (the action), "
                                 f"got {tuple(bias.shape)}")
            policy.action_net.bias.copy_(bias)
    else:  # pragma: no cover
        raise TypeError(f"unsupported model {type(model).__name__}")
