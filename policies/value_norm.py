"""MAPPO's ValueNorm (Yu et al. 2022): running mean/std of the returns, kept as torch buffers."""

from __future__ import annotations

from typing import Optional

import torch
from torch import nn


class ValueNorm(nn.Module):
    """Debiased exponential running mean and mean-square of the value targets (official MAPPO's scheme)."""

    def __init__(self, beta: float = 0.99999, epsilon: float = 1e-5) -> None:
        super().__init__()
        self.beta, self.epsilon = beta, epsilon
        self.register_buffer("running_mean", torch.zeros(()))
        self.register_buffer("running_mean_sq", torch.zeros(()))
        self.register_buffer("debiasing_term", torch.zeros(()))

    def stats(self) -> tuple[torch.Tensor, torch.Tensor]:
        d = self.debiasing_term.clamp(min=self.epsilon)
        mean = self.running_mean / d
        var = (self.running_mean_sq / d - mean**2).clamp(min=1e-2)
        return mean, var.sqrt()

    @torch.no_grad()
    def update(self, values: torch.Tensor) -> None:
        values = values.detach().reshape(-1).to(self.running_mean.dtype)
        self.running_mean.mul_(self.beta).add_(values.mean() * (1 - self.beta))
        self.running_mean_sq.mul_(self.beta).add_((values**2).mean() * (1 - self.beta))
        self.debiasing_term.mul_(self.beta).add_(1 - self.beta)

    @torch.no_grad()
    def restart(self, values: torch.Tensor, head: Optional[nn.Linear] = None) -> None:
        """Forget the running statistics and start them again from ``values``, as a fresh ValueNorm after
        one :meth:`update`.

        With ``head``, the linear layer whose output this normalizer de-normalizes, its weights are rescaled so
        that its de-normalized outputs stay the same (PopArt's output-preserving step, van Hasselt et al. 2016):
        ``w' = w s / s'`` and ``b' = (s b + m - m') / s'`` for the old and new mean and std ``m, s`` and ``m', s'``.

        Why: with ``beta`` near 1 the statistics weigh every update since the start of training about equally, so
        a policy fine-tuned long after its first returns is normalized by them. The campaign's shipped checkpoint
        carries a std of 158 where its own returns in one rollout spread by 8-19, so the value targets PPO fits
        vary by only 0.05-0.12 (``policies/pretrained/campaign/critic_diagnostic.md``).
        """
        old_mean, old_std = self.stats()
        for buf in (self.running_mean, self.running_mean_sq, self.debiasing_term):
            buf.zero_()
        self.update(values)
        if head is not None:
            new_mean, new_std = self.stats()
            head.weight.mul_(old_std / new_std)
            head.bias.mul_(old_std).add_(old_mean - new_mean).div_(new_std)

    def normalize(self, values: torch.Tensor) -> torch.Tensor:
        mean, std = self.stats()
        return (values - mean) / std

    def denormalize(self, values: torch.Tensor) -> torch.Tensor:
        mean, std = self.stats()
        return values * std + mean
