"""The graph MAPPO networks as an RLlib ``TorchRLModule`` (new API stack): one module shared by every UAV.

:class:`GraphMAPPORLModule` holds a :class:`policies.policy.GraphMAPPOPolicy` (``self.policy``) and
uses its modules as they are: the voxel CNN, the conflict-aware graph attention, the split MLP
extractor, the hybrid head and the centralized value head. No torch code is copied, so the SB3
policy's ``state_dict`` is this module's ``policy.state_dict`` (:func:`copy_sb3_to_rllib`,
:func:`copy_rllib_to_sb3`).

- Actor: ``[logits (masked) | refinement means of every primitive | log_std]`` for
  :class:`policies.rllib.distribution.TorchHybridDistribution`. The primitive mask is the
  observation's ``primitive_mask`` entry, as in SB3 (``policy.masked``).
- Critic (``ValueFunctionAPI``): the policy's value path on ``[actor features | state features]``.
  The global ``state`` is an observation entry that only this path reads (added by
  :class:`policies.rllib.inactive.InactiveAgentsWrapper`); the actor never sees it.
- ``model_config``: ``{"policy_kwargs": {...}}``, the keywords of :class:`GraphMAPPOPolicy`
  (``features_extractor_kwargs``, ``pi``, ``vf``, ``log_std_init``, ``value_norm``, ...).
  With ``value_norm`` (default on, as in SB3) the value head predicts normalized returns;
  :class:`policies.rllib.learner.MAPPOTorchLearner` updates the statistics and fits it, and
  ``compute_values`` returns de-normalized values.
"""

from __future__ import annotations

from typing import Any, Optional

import torch
from ray.rllib.core.columns import Columns
from ray.rllib.core.rl_module.apis import ValueFunctionAPI
from ray.rllib.core.rl_module.torch import TorchRLModule

from policies.policy import GraphMAPPOPolicy
from policies.rllib.distribution import hybrid_distribution_cls

__all__ = ["GraphMAPPORLModule", "copy_sb3_to_rllib", "copy_rllib_to_sb3", "policy_kwargs_of"]


class GraphMAPPORLModule(TorchRLModule, ValueFunctionAPI):
    """See the module docstring."""

    def setup(self) -> None:
        kwargs = dict((self.model_config or {}).get("policy_kwargs", {}))
        self.policy = GraphMAPPOPolicy(self.observation_space, self.action_space, lambda _: 0.0, **kwargs)
        self.policy.optimizer = None  # RLlib's Learner owns the optimizer
        dist = self.policy.action_dist
        self.action_dist_cls = hybrid_distribution_cls(dist.n_primitives, dist.refine_dim, dist.entropy_weights)

    def _dist_inputs(self, obs: dict, features: torch.Tensor) -> torch.Tensor:
        p = self.policy
        latent = p.mlp_extractor.forward_actor(features)
        dist = p._get_action_dist_from_latent(latent, p.primitive_mask_of(obs))
        means = dist.refine_means_all()
        b = latent.shape[0]
        return torch.cat([dist.distribution.logits, means.reshape(b, -1), p.log_std.expand(b, -1)], dim=-1)

    def _forward(self, batch: dict, **kwargs: Any) -> dict:
        obs = batch[Columns.OBS]
        return {Columns.ACTION_DIST_INPUTS: self._dist_inputs(obs, self.policy.extract_features(obs))}

    def _forward_train(self, batch: dict, **kwargs: Any) -> dict:
        obs = batch[Columns.OBS]
        features = self.policy.extract_features(obs)
        return {Columns.ACTION_DIST_INPUTS: self._dist_inputs(obs, features), Columns.EMBEDDINGS: features}

    def compute_values(self, batch: dict, embeddings: Optional[torch.Tensor] = None) -> torch.Tensor:
        p = self.policy
        features = p.extract_features(batch[Columns.OBS]) if embeddings is None else embeddings
        return p._denorm(p.value_net(p.mlp_extractor.forward_critic(features))).squeeze(-1)


def policy_kwargs_of(sb3_policy: GraphMAPPOPolicy) -> dict:
    """The keywords that rebuild ``sb3_policy``'s architecture (for ``model_config["policy_kwargs"]``)."""
    data = sb3_policy._get_constructor_parameters()
    for key in ("observation_space", "action_space", "lr_schedule", "optimizer_class", "optimizer_kwargs",
                "net_arch", "activation_fn", "normalize_images"):
        data.pop(key, None)
    return data


def copy_sb3_to_rllib(sb3_policy: GraphMAPPOPolicy, module: GraphMAPPORLModule) -> None:
    """Load the SB3 policy's weights (ValueNorm statistics included) into the RLModule."""
    if sb3_policy.use_value_norm != module.policy.use_value_norm:
        raise ValueError(f"value_norm differs (SB3 {sb3_policy.use_value_norm}, RLModule {module.policy.use_value_norm}): "
                         "build the module with model_config={'policy_kwargs': policy_kwargs_of(sb3_policy)}")
    module.policy.load_state_dict(sb3_policy.state_dict(), strict=True)


def copy_rllib_to_sb3(module: GraphMAPPORLModule, sb3_policy: GraphMAPPOPolicy) -> None:
    """Load the RLModule's weights into an SB3 policy of the same architecture."""
    if sb3_policy.use_value_norm != module.policy.use_value_norm:
        raise ValueError(f"value_norm differs (RLModule {module.policy.use_value_norm}, SB3 {sb3_policy.use_value_norm})")
    sb3_policy.load_state_dict(module.policy.state_dict(), strict=True)
