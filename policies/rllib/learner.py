"""RLlib's PPO learner with MAPPO's ValueNorm: the value head fits normalized returns, as in the SB3 trainer.

Without it the critic's squared error on raw returns (order 10^2-10^3 per UAV here) outweighs the
policy loss by 10^5 and, through the shared global gradient clip, all but stops the actor
(measured on the first iteration: value loss 6.8e5, gradient norm 8e3 against a clip of 10).
Official MAPPO updates ValueNorm with each minibatch's targets inside the value loss; so does
:class:`MAPPOTorchLearner`. The module's ``compute_values`` returns de-normalized values
everywhere else (GAE, bootstrapping), so advantages stay in reward units.
"""

from __future__ import annotations

from typing import Any

import torch
from ray.rllib.algorithms.ppo.torch.ppo_torch_learner import PPOTorchLearner
from ray.rllib.evaluation.postprocessing import Postprocessing

__all__ = ["MAPPOTorchLearner"]


class MAPPOTorchLearner(PPOTorchLearner):
    """PPO's loss with the value targets and predictions in ValueNorm units (modules with ``policy.use_value_norm``)."""

    def compute_loss_for_module(self, *, module_id, config, batch: dict, fwd_out: dict) -> Any:
        policy = getattr(self.module[module_id].unwrapped(), "policy", None)
        if policy is None or not getattr(policy, "use_value_norm", False):
            return super().compute_loss_for_module(module_id=module_id, config=config, batch=batch, fwd_out=fwd_out)
        targets = batch[Postprocessing.VALUE_TARGETS]
        policy.value_normalizer.update(targets)
        batch = dict(batch)
        with torch.no_grad():
            batch[Postprocessing.VALUE_TARGETS] = policy.value_normalizer.normalize(targets)
        policy.normalized_values = True
        try:
            return super().compute_loss_for_module(module_id=module_id, config=config, batch=batch, fwd_out=fwd_out)
        finally:
            policy.normalized_values = False
