"""Keep a fine-tuned actor near its warm start: the exact KL of two hybrid policies and an anchor phase.

PPO fine-tuning of the imitation policy improves the *sampled* policy it explores with, and in
doing so moved the *deterministic* policy that deployment runs away from the imitation policy and
made it worse (``policies/pretrained/campaign/README.md``). Kickstarting (Schmitt et al. 2018) and
DAPG (Rajeswaran et al. 2018) keep the learner near the teacher with a divergence term. Here the
term is applied as an auxiliary phase after each PPO update, the way Phasic Policy Gradient
(Cobbe et al. 2021) distils between updates: ``epochs`` passes over the rollout's observations
that minimise ``KL(teacher || student)``, with an Adam optimizer of its own (its gradient scale is
not PPO's, and it must not disturb the PPO optimizer's moment estimates). The teacher is frozen.

The KL of ``pi(k, u) = pi_d(k) pi_p(u | k)`` with diagonal Gaussians ``pi_p``:
``KL = KL(pi_d^T || pi_d^S) + sum_k pi_d^T(k) KL(N(mu_k^T, s_T) || N(mu_k^S, s_S))``, exact.
"""

from __future__ import annotations

import copy
from typing import Optional

import numpy as np
import torch

from policies.distribution import apply_primitive_mask

__all__ = ["hybrid_kl", "AnchorPhase"]


def hybrid_kl(t_logits: torch.Tensor, t_means: torch.Tensor, t_log_std: torch.Tensor, s_logits: torch.Tensor,
              s_means: torch.Tensor, s_log_std: torch.Tensor,
              primitive_mask: Optional[torch.Tensor] = None) -> torch.Tensor:
    """``KL(teacher || student)`` per row, ``(B,)``.

    :param t_logits: ``(B, K)`` teacher primitive logits; ``s_logits`` the student's.
    :param t_means: ``(B, K, D)`` teacher refinement means for every primitive; ``s_means`` the student's.
    :param t_log_std: ``(D,)`` (or per row, ``(B, D)``) teacher refinement log-std; ``s_log_std`` the student's.
    :param primitive_mask: optional ``(B, K)``: both categoricals are masked with it (as in rollouts).
    """
    t_lp = torch.log_softmax(apply_primitive_mask(t_logits, primitive_mask), dim=-1)
    s_lp = torch.log_softmax(apply_primitive_mask(s_logits, primitive_mask), dim=-1)
    p_t = t_lp.exp()
    kl_d = (p_t * (t_lp - s_lp)).sum(-1)
    if t_log_std.dim() > 1:
        t_log_std = t_log_std[..., None, :]
    if s_log_std.dim() > 1:
        s_log_std = s_log_std[..., None, :]
    var_t, var_s = torch.exp(2 * t_log_std), torch.exp(2 * s_log_std)
    kl_g = (s_log_std - t_log_std + (var_t + (t_means - s_means) ** 2) / (2 * var_s) - 0.5).sum(-1)  # (B, K)
    return kl_d + (p_t * kl_g).sum(-1)


class AnchorPhase:
    """After each PPO update, ``epochs`` passes of ``KL(teacher || student)`` on the rollout buffer.

    The frozen teacher runs once per rollout (:meth:`teacher_parts`), not once per pass.

    :param teacher: a frozen copy is kept (a :class:`policies.policy.GraphMAPPOPolicy` of the same architecture).
    :param learning_rate: of the phase's own Adam, over the actor's parameters (the critic's own
        modules are left out: the KL does not depend on them).
    :param epochs: passes over the buffer per PPO update; ``batch_size`` as PPO's.
    """

    def __init__(self, teacher, learning_rate: float = 1e-5, epochs: int = 1) -> None:
        if epochs < 1:
            raise ValueError(f"anchor epochs must be >= 1, got {epochs!r}")
        if not learning_rate > 0:
            raise ValueError(f"anchor learning_rate must be > 0, got {learning_rate!r}")
        self.teacher = copy.deepcopy(teacher).eval()
        for p in self.teacher.parameters():
            p.requires_grad_(False)
        self.learning_rate, self.epochs = float(learning_rate), int(epochs)
        self.optimizer: Optional[torch.optim.Optimizer] = None

    @staticmethod
    def _parts(policy, obs):
        dist = policy.get_distribution(obs)
        return dist.distribution.logits, dist.refine_means_all(), policy.log_std

    def kl(self, policy, obs) -> torch.Tensor:
        """``(B,)`` KL of the teacher to ``policy`` on a batch of observations (masks included via the logits)."""
        with torch.no_grad():
            t = self._parts(self.teacher, obs)
        s = self._parts(policy, obs)
        # the logits are already masked by get_distribution: masked entries are MASKED_LOGIT in both
        return hybrid_kl(*t, *s)

    def teacher_parts(self, buffer, batch_size: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The frozen teacher's logits ``(T, K)`` and means ``(T, K, D)`` on every sample of the buffer, and its log-std.

        Computed once per rollout: the teacher does not change between the phase's epochs.
        """
        total = buffer.buffer_size * buffer.n_envs
        logits, means = [], []
        with torch.no_grad():
            for start in range(0, total, batch_size):
                obs = buffer._get_samples(np.arange(start, min(start + batch_size, total))).observations
                lg, mu, log_std = self._parts(self.teacher, obs)
                logits.append(lg)
                means.append(mu)
        return torch.cat(logits), torch.cat(means), log_std

    def run(self, policy, buffer, batch_size: int, actor_params: list[torch.nn.Parameter],
            max_grad_norm: float = 10.0) -> tuple[float, float]:
        """The phase; returns the mean KL over the first and over the last pass.

        ``buffer`` is the SB3 rollout buffer after PPO's update (its arrays flattened by ``get``);
        minibatches are drawn as ``get`` draws them (a fresh ``np.random`` permutation per pass).
        """
        if self.optimizer is None:
            self.optimizer = torch.optim.Adam(actor_params, lr=self.learning_rate, eps=1e-5)
        if not buffer.generator_ready:
            next(buffer.get(batch_size))  # flattens the (steps, envs) arrays to samples
        t_logits, t_means, t_log_std = self.teacher_parts(buffer, batch_size)
        total = len(t_logits)  # one row per sample of the buffer
        first, last = [], []
        for epoch in range(self.epochs):
            kls = []
            order = np.random.permutation(total)
            for start in range(0, total, batch_size):
                idx = order[start:start + batch_size]
                t = torch.as_tensor(idx)
                s = self._parts(policy, buffer._get_samples(idx).observations)
                loss = hybrid_kl(t_logits[t], t_means[t], t_log_std, *s).mean()
                self.optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(actor_params, max_grad_norm)
                self.optimizer.step()
                kls.append(float(loss.detach()))
            (first if epoch == 0 else last).extend(kls)
        mean = lambda v: float(sum(v) / len(v)) if v else float("nan")  # noqa: E731
        return mean(first), mean(last or first)
