"""Hybrid (parameterised) action distribution for stable-baselines3 (paper Sec. IV.F, eq. 4 and 9).

``pi(k, u | s) = pi_d(k | s) * pi_p(u | s, k)``:

- ``pi_d``: categorical over the ``n_primitives`` (15) motion primitives, logits = ``Linear(latent)``.
- ``pi_p``: diagonal Gaussian over the ``refine_dim`` (9) refinement values with mean
  ``MLP([embed(k), latent])`` (one *shared* conditional module for all primitives) and a learned,
  state- and primitive-independent ``log_std`` per dimension (as SB3's ``DiagGaussianDistribution``).

SB3 sees the action as a flat ``Box`` of shape ``(1 + refine_dim,)``: ``[k (float), u (refine_dim)]``.
``sample``/``mode`` return the *unclipped* ``u`` (SB3 stores it with its log-prob in the rollout
buffer and only a clipped copy goes to ``env.step``; the env wrapper rounds and clips ``k``).
``log_prob`` rounds and clips column 0 to an integer index. Use ``squash_output=False``, ``use_sde=False``.

Primitive mask (optional, ``proba_distribution(..., primitive_mask=m)``): ``pi_d`` becomes the
categorical over the allowed primitives only, ``softmax`` of the logits with the masked ones set
to :data:`MASKED_LOGIT` (as sb3-contrib's ``MaskableCategorical``: a finite value, so a masked
primitive has probability 0 and a log-probability that stays finite). ``sample``, ``mode``,
``log_prob`` and ``entropy`` all use it, so training optimises the distribution that deployment
samples. A row with no allowed primitive (an absorbing slot of a crashed UAV has an all-zero
mask) is left unmasked.

Entropy: ``entropy() = w_d * H_d + w_p * H_p``. The 9-dim Gaussian entropy (about 12.8 nats at std 1,
``9 * (0.5 * log(2 pi e) + log_std)``) is a differential entropy in arbitrary units and dwarfs
``H_d <= log 15 ~ 2.7``: unweighted, the ``ent_coef`` bonus would be mostly a constant push on the 9
``log_std`` values (d H_p / d log_std_i = 1) and the logged entropy would hide the categorical part.
``w_p = 0.1`` by default keeps the two bonuses on a comparable scale; both parts are available
unweighted through :meth:`HybridActionDistribution.entropy_parts`. Because ``log_std`` does not
depend on ``k``, ``E_k[H_p(. | k)] = H_p`` and ``H_d + H_p`` is the exact joint entropy.
"""

from __future__ import annotations

import math
from typing import Optional, TypeVar

import torch
from stable_baselines3.common.distributions import Distribution
from torch import nn
from torch.distributions import Categorical, Normal

__all__ = ["HybridActionDistribution", "MASKED_LOGIT", "allowed_primitives", "apply_primitive_mask"]

MASKED_LOGIT = -1e8
"""Logit of a masked primitive: ``exp`` underflows to 0 in float32, and ``0 * MASKED_LOGIT`` is 0 in the entropy."""


def apply_primitive_mask(logits: torch.Tensor, primitive_mask: Optional[torch.Tensor]) -> torch.Tensor:
    """``(B, K)`` logits with the primitives where ``primitive_mask <= 0.5`` set to :data:`MASKED_LOGIT`.

    Rows whose mask allows nothing keep all their logits. ``None`` returns ``logits`` unchanged.
    """
    if primitive_mask is None:
        return logits
    return logits.masked_fill(~allowed_primitives(primitive_mask.to(logits.device)), MASKED_LOGIT)


def allowed_primitives(primitive_mask: torch.Tensor) -> torch.Tensor:
    """``(B, K)`` bool: the primitives a mask allows (``> 0.5``); a row that allows nothing allows all."""
    allowed = primitive_mask.float() > 0.5
    return allowed | ~allowed.any(dim=-1, keepdim=True)

SelfHybrid = TypeVar("SelfHybrid", bound="HybridActionDistribution")

_HALF_LOG_2PI_E = 0.5 * math.log(2.0 * math.pi * math.e)
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


class HybridActionDistribution(Distribution):
    """Categorical primitive + conditional diagonal Gaussian refinement.

    :param n_primitives: number of discrete primitives K (15).
    :param refine_dim: number of refinement values (9).
    :param embed_dim: size of the learned primitive embedding.
    :param hidden_dim: hidden width of the conditional MLP (two ``Tanh`` layers).
    :param entropy_weights: ``(w_d, w_p)`` used by :meth:`entropy`.

    Flat actions are ``(B, 1 + refine_dim)`` float: column 0 the primitive index, then ``u``.
    """

    distribution: Categorical

    def __init__(
        self,
        n_primitives: int = 15,
        refine_dim: int = 9,
        embed_dim: int = 16,
        hidden_dim: int = 64,
        entropy_weights: tuple[float, float] = (1.0, 0.1),
    ) -> None:
        super().__init__()
        self.n_primitives = int(n_primitives)
        self.refine_dim = int(refine_dim)
        self.action_dim = 1 + self.refine_dim
        self.embed_dim = int(embed_dim)
        self.hidden_dim = int(hidden_dim)
        self.entropy_weights = (float(entropy_weights[0]), float(entropy_weights[1]))
        # set by proba_distribution_net (shared with the policy, which registers them as submodules)
        self.embedding: Optional[nn.Embedding] = None
        self.refine_net: Optional[nn.Module] = None
        self.log_std: Optional[nn.Parameter] = None
        # set by proba_distribution
        self.latent: Optional[torch.Tensor] = None

    # ------------------------------------------------------------------ construction
    def proba_distribution_net(
        self, latent_dim: int, log_std_init: float = -0.5
    ) -> tuple[nn.Linear, nn.Embedding, nn.Sequential, nn.Parameter]:
        """Create the head's modules. The caller (the policy) must register all four so that they
        are trained and saved; this object keeps references to the last three.

        :param latent_dim: width of the actor latent ``z`` (``(B, latent_dim)``).
        :param log_std_init: initial ``log_std`` of every refinement dimension.
        :return: ``(action_logits: Linear(latent_dim, K), embedding: Embedding(K, embed_dim),
            refine_net: MLP(embed_dim + latent_dim -> refine_dim), log_std: Parameter(refine_dim))``.
            The logits layer and the MLP output layer are orthogonally initialised with gain 0.01
            (near-uniform primitives, near-zero refinement means), as SB3 does for ``action_net``.
        """
        action_logits = nn.Linear(latent_dim, self.n_primitives)
        embedding = nn.Embedding(self.n_primitives, self.embed_dim)
        refine_net = nn.Sequential(
            nn.Linear(self.embed_dim + latent_dim, self.hidden_dim),
            nn.Tanh(),
            nn.Linear(self.hidden_dim, self.hidden_dim),
            nn.Tanh(),
            nn.Linear(self.hidden_dim, self.refine_dim),
        )
        for layer in refine_net:
            if isinstance(layer, nn.Linear):
                nn.init.orthogonal_(layer.weight, gain=math.sqrt(2))
                nn.init.zeros_(layer.bias)
        nn.init.orthogonal_(refine_net[-1].weight, gain=0.01)
        nn.init.orthogonal_(action_logits.weight, gain=0.01)
        nn.init.zeros_(action_logits.bias)
        log_std = nn.Parameter(torch.full((self.refine_dim,), float(log_std_init)), requires_grad=True)
        self.embedding, self.refine_net, self.log_std = embedding, refine_net, log_std
        return action_logits, embedding, refine_net, log_std

    def proba_distribution(self: SelfHybrid, action_logits: torch.Tensor, latent: torch.Tensor,
                           primitive_mask: Optional[torch.Tensor] = None) -> SelfHybrid:
        """Set the distribution for a batch.

        :param action_logits: ``(B, K)`` primitive logits (``action_logits(latent)``).
        :param latent: ``(B, latent_dim)`` actor latent, fed to the conditional MLP.
        :param primitive_mask: optional ``(B, K)``, 1 for the allowed primitives (module docstring).
        :return: self
        """
        if self.refine_net is None:
            raise RuntimeError("call proba_distribution_net before proba_distribution")
        self.distribution = Categorical(logits=apply_primitive_mask(action_logits, primitive_mask))
        self.latent = latent
        return self

    # ------------------------------------------------------------------ pieces
    def refine_mean(self, primitive: torch.Tensor) -> torch.Tensor:
        """Gaussian mean for the given primitives: ``(B,)`` long -> ``(B, refine_dim)``."""
        assert self.latent is not None and self.embedding is not None and self.refine_net is not None
        return self.refine_net(torch.cat([self.embedding(primitive), self.latent], dim=-1))

    def refine_means_all(self) -> torch.Tensor:
        """Gaussian means for every primitive of every row: ``(B, K, refine_dim)``."""
        assert self.latent is not None and self.embedding is not None and self.refine_net is not None
        b, k = self.latent.shape[0], self.n_primitives
        every = torch.arange(k, device=self.latent.device).repeat(b)  # row-major: row i's K candidates together
        flat = self.refine_net(torch.cat([self.embedding(every), self.latent.repeat_interleave(k, dim=0)], dim=-1))
        return flat.reshape(b, k, -1)

    def refine_distribution(self, primitive: torch.Tensor) -> Normal:
        """``pi_p(. | s, k)`` as a torch ``Normal`` of batch shape ``(B, refine_dim)``."""
        mean = self.refine_mean(primitive)
        return Normal(mean, self.log_std.exp().expand_as(mean))  # type: ignore[union-attr]

    def primitive_index(self, actions: torch.Tensor) -> torch.Tensor:
        """Column 0 of flat actions rounded (half to even, like ``np.rint``) and clipped: ``(B,)`` long."""
        return actions[..., 0].round().clamp(0, self.n_primitives - 1).long()

    def log_prob_parts(self, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(log pi_d(k), log pi_p(u | k))``, each ``(B,)``, for flat actions ``(B, 1 + refine_dim)``."""
        k = self.primitive_index(actions)
        u = actions[..., 1:]
        mean = self.refine_mean(k)
        log_std = self.log_std
        z = (u - mean) * torch.exp(-log_std)  # type: ignore[operator]
        lp_p = (-0.5 * z * z - log_std - _HALF_LOG_2PI).sum(dim=-1)
        return self.distribution.log_prob(k), lp_p

    def entropy_parts(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Unweighted ``(H_d, H_p)``, each ``(B,)``; ``H_p = sum_i (log_std_i + 0.5 log(2 pi e))``."""
        h_d = self.distribution.entropy()
        h_p = (self.log_std + _HALF_LOG_2PI_E).sum()  # type: ignore[operator]
        return h_d, h_p.expand_as(h_d)

    # ------------------------------------------------------------------ SB3 interface
    def log_prob(self, actions: torch.Tensor) -> torch.Tensor:
        """``log pi(k, u) = log pi_d(k) + log pi_p(u | k)`` (eq. 9): ``(B, 1 + refine_dim) -> (B,)``."""
        lp_d, lp_p = self.log_prob_parts(actions)
        return lp_d + lp_p

    def entropy(self) -> torch.Tensor:
        """Weighted entropy ``w_d * H_d + w_p * H_p``: ``(B,)`` (see the module docstring)."""
        h_d, h_p = self.entropy_parts()
        w_d, w_p = self.entropy_weights
        return w_d * h_d + w_p * h_p

    def _flat(self, k: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return torch.cat([k.to(u.dtype)[:, None], u], dim=-1)

    def sample(self) -> torch.Tensor:
        """Sample ``k ~ pi_d`` then ``u ~ pi_p(. | k)`` (reparameterised): ``(B, 1 + refine_dim)`` float."""
        k = self.distribution.sample()
        u = self.refine_distribution(k).rsample()
        return self._flat(k, u)

    def mode(self) -> torch.Tensor:
        """``k = argmax pi_d`` and ``u`` = the Gaussian mean for that ``k``: ``(B, 1 + refine_dim)``."""
        k = torch.argmax(self.distribution.logits, dim=-1)
        return self._flat(k, self.refine_mean(k))

    def actions_from_params(
        self, action_logits: torch.Tensor, latent: torch.Tensor, deterministic: bool = False
    ) -> torch.Tensor:
        """:meth:`proba_distribution` then :meth:`get_actions`."""
        self.proba_distribution(action_logits, latent)
        return self.get_actions(deterministic=deterministic)

    def log_prob_from_params(self, action_logits: torch.Tensor, latent: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Sampled actions ``(B, 1 + refine_dim)`` and their log-probabilities ``(B,)``."""
        actions = self.actions_from_params(action_logits, latent)
        return actions, self.log_prob(actions)
