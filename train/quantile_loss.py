"""TQC's quantile Huber loss with its gradient in closed form: the same value and gradient as sb3-contrib's
``quantile_huber_loss`` (TQC's case), at a third of its cost on the CPU.

TQC's critic loss is the mean over ``(batch, critic, quantile i, target j)`` of
``|tau_i - 1{delta < 0}| * huber(delta)``, ``delta = target_j - current_i``, ``tau_i = (i + 1/2) / n_quantiles``
(Kuznetsov et al., ICML 2020, eq. 7, with sb3-contrib's mean in place of the sum). With ``u = clip(delta, -1, 1)``
the Huber term is ``u * (delta - u / 2)`` and its derivative in ``delta`` is ``u``, so

    dL/d current_i = -sum_j |tau_i - 1{delta_ij < 0}| * u_ij / N

(``N`` the number of terms). Autograd through sb3-contrib's version keeps and walks back through every
``(B, C, Q, T)`` intermediate (the loss is most of a TQC update on a 2-core CPU: ``python
benchmarks/bench_train.py --only tqc-loss``); this one keeps a ``(B, C, Q)`` sum.
"""

from __future__ import annotations

from typing import Any

import torch as th
from sb3_contrib.common.utils import quantile_huber_loss as reference


class _QuantileHuberLoss(th.autograd.Function):
    """Mean quantile Huber loss of ``current`` (B, C, Q) against a constant ``target`` (B, 1, T)."""

    @staticmethod
    def forward(ctx: Any, current: th.Tensor, target: th.Tensor) -> th.Tensor:
        n_quantiles = current.shape[-1]
        tau = (th.arange(n_quantiles, device=current.device, dtype=current.dtype) + 0.5) / n_quantiles
        tau = tau.view(1, 1, n_quantiles, 1)
        delta = target.unsqueeze(-2) - current.unsqueeze(-1)  # (B, C, Q, T)
        clipped = delta.clamp(-1.0, 1.0)
        weighted = th.where(delta < 0, 1.0 - tau, tau).mul_(clipped)  # |tau - 1{delta < 0}| * u
        n_terms = delta.numel()
        loss = (weighted * delta.sub_(clipped, alpha=0.5)).sum() / n_terms  # huber = u * (delta - u / 2)
        ctx.save_for_backward(weighted.sum(-1))
        ctx.n_terms = n_terms
        return loss

    @staticmethod
    def backward(ctx: Any, grad_output: th.Tensor) -> tuple[th.Tensor, None]:
        (weighted_sum,) = ctx.saved_tensors
        return -grad_output * weighted_sum / ctx.n_terms, None


def quantile_huber_loss(current_quantiles: th.Tensor, target_quantiles: th.Tensor,
                        cum_prob: th.Tensor | None = None, sum_over_quantiles: bool = True) -> th.Tensor:
    """sb3-contrib's ``quantile_huber_loss``, its TQC case (``current`` (B, C, Q), a ``target`` (B, 1, T) without
    gradient, the default ``cum_prob``, ``sum_over_quantiles=False``) in closed form; any other call goes to
    sb3-contrib's function."""
    if (cum_prob is not None or sum_over_quantiles or current_quantiles.ndim != 3 or target_quantiles.ndim != 3
            or target_quantiles.shape[1] != 1 or target_quantiles.shape[0] != current_quantiles.shape[0]
            or target_quantiles.requires_grad):
        return reference(current_quantiles, target_quantiles, cum_prob=cum_prob,
                         sum_over_quantiles=sum_over_quantiles)
    return _QuantileHuberLoss.apply(current_quantiles, target_quantiles)
