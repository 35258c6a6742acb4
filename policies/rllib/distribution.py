"""The hybrid primitive + refinement distribution as an RLlib ``TorchDistribution`` (new API stack).

RLlib builds a distribution from one tensor (``Columns.ACTION_DIST_INPUTS``), but the refinement
mean depends on the primitive drawn first (:class:`policies.distribution.HybridActionDistribution`
evaluates its conditional MLP after sampling ``k``). So the RLModule evaluates that MLP for every
primitive and passes ``[logits (K) | means (K x D) | log_std (D)]``; ``mean(k)`` is then a lookup,
and sample, log-probability and entropy are those of the SB3 distribution (a test compares them).
The logits arrive already masked (:data:`policies.distribution.MASKED_LOGIT` for masked
primitives), so the mask holds in sampling, log-probabilities, entropy and the KL.

Actions are the flat ``Box(1 + D)`` of :class:`policies.rllib.inactive.InactiveAgentsWrapper`:
``[k, u]``, with ``u`` unclipped (the wrapper clips the copy that reaches the env), as in SB3.
"""

from __future__ import annotations

import math
import gymnasium as gym
import torch
from ray.rllib.core.distribution.torch.torch_distribution import TorchDistribution
from torch.distributions import Categorical, Normal

from policies.anchor import hybrid_kl

__all__ = ["hybrid_distribution_cls", "TorchHybridDistribution"]

_HALF_LOG_2PI_E = 0.5 * math.log(2.0 * math.pi * math.e)


class TorchHybridDistribution(TorchDistribution):
    """``pi(k, u) = Cat(k; logits) N(u; mean_k, exp(log_std))`` from ``[logits | means | log_std]`` rows.

    RLlib calls ``from_logits(inputs)`` alone: :func:`hybrid_distribution_cls` binds ``K``, ``D``
    and the entropy weights with RLlib's own ``get_partial_dist_cls``.
    """

    def __init__(self, logits: torch.Tensor, means: torch.Tensor, log_std: torch.Tensor,
                 entropy_weights: tuple[float, float] = (1.0, 0.1)) -> None:
        self.logits, self.means, self.log_std = logits, means, log_std
        self.n_primitives, self.refine_dim = means.shape[-2], means.shape[-1]
        self.entropy_weights = (float(entropy_weights[0]), float(entropy_weights[1]))
        super().__init__()

    def _get_torch_distribution(self, *args, **kwargs) -> Categorical:
        return Categorical(logits=self.logits)

    @classmethod
    def from_logits(cls, logits: torch.Tensor, n_primitives: int = 15, refine_dim: int = 9,
                    entropy_weights: tuple[float, float] = (1.0, 0.1), **kwargs) -> "TorchHybridDistribution":
        k, d = int(n_primitives), int(refine_dim)
        if logits.shape[-1] != k + k * d + d:
            raise ValueError(f"hybrid distribution inputs must have {k + k * d + d} columns, got {logits.shape[-1]}")
        means = logits[..., k:k + k * d].reshape(*logits.shape[:-1], k, d)
        return cls(logits[..., :k], means, logits[..., k + k * d:], entropy_weights)

    @staticmethod
    def required_input_dim(space: gym.Space, n_primitives: int = 15, refine_dim: int = 9, **kwargs) -> int:
        return n_primitives + n_primitives * refine_dim + refine_dim

    def _mean_of(self, k: torch.Tensor) -> torch.Tensor:
        idx = k.long()[..., None, None].expand(*k.shape, 1, self.refine_dim)
        return self.means.gather(-2, idx).squeeze(-2)

    def _k(self, actions: torch.Tensor) -> torch.Tensor:
        return actions[..., 0].round().clamp(0, self.n_primitives - 1).long()

    def logp(self, value: torch.Tensor, **kwargs) -> torch.Tensor:
        k = self._k(value)
        normal = Normal(self._mean_of(k), self.log_std.exp())
        return self._dist.log_prob(k) + normal.log_prob(value[..., 1:]).sum(-1)

    def entropy(self) -> torch.Tensor:
        w_d, w_p = self.entropy_weights
        return w_d * self._dist.entropy() + w_p * (self.log_std + _HALF_LOG_2PI_E).sum(-1)

    def kl(self, other: "TorchHybridDistribution") -> torch.Tensor:
        return hybrid_kl(self.logits, self.means, self.log_std, other.logits, other.means, other.log_std)

    def _flat(self, k: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return torch.cat([k.to(u.dtype)[..., None], u], dim=-1)

    def sample(self, *, sample_shape=None) -> torch.Tensor:
        with torch.no_grad():
            return self.rsample(sample_shape=sample_shape)

    def rsample(self, *, sample_shape=None) -> torch.Tensor:
        if sample_shape:
            raise NotImplementedError("sample_shape is not supported")
        k = self._dist.sample()
        mean = self._mean_of(k)
        return self._flat(k, mean + self.log_std.exp() * torch.randn_like(mean))

    def mode(self) -> torch.Tensor:
        """The most likely primitive and its mean refinement (the deterministic action)."""
        k = torch.argmax(self.logits, dim=-1)
        return self._flat(k, self._mean_of(k))

    def to_deterministic(self) -> "_Deterministic":
        return _Deterministic(self.mode())


class _Deterministic(TorchDistribution):
    """A point mass at the hybrid mode (what RLlib samples when ``explore=False``)."""

    def __init__(self, loc: torch.Tensor) -> None:
        self.loc = loc
        super().__init__()

    def _get_torch_distribution(self, *args, **kwargs):
        return None

    def sample(self, *, sample_shape=None) -> torch.Tensor:
        return self.loc

    rsample = sample

    def logp(self, value: torch.Tensor, **kwargs) -> torch.Tensor:
        return torch.zeros(value.shape[:-1], device=value.device)

    def entropy(self) -> torch.Tensor:
        return torch.zeros(self.loc.shape[:-1], device=self.loc.device)

    def kl(self, other) -> torch.Tensor:
        raise NotImplementedError

    @staticmethod
    def required_input_dim(space: gym.Space, **kwargs) -> int:
        return int(space.shape[0])

    @classmethod
    def from_logits(cls, logits: torch.Tensor, **kwargs) -> "_Deterministic":
        return cls(logits)


def hybrid_distribution_cls(n_primitives: int = 15, refine_dim: int = 9,
                            entropy_weights: tuple[float, float] = (1.0, 0.1)) -> type[TorchHybridDistribution]:
    """:class:`TorchHybridDistribution` with ``K``, ``D`` and the policy's entropy weights bound (RLlib's partial class)."""
    return TorchHybridDistribution.get_partial_dist_cls(n_primitives=int(n_primitives), refine_dim=int(refine_dim),
                                                        entropy_weights=tuple(entropy_weights))
