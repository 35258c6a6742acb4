"""MAPPO on stable-baselines3: PPO with the graph policy, ValueNorm and a log-prob consistency check."""

from __future__ import annotations

from typing import Any, Optional

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import DictRolloutBuffer

from policies.policy import GraphMAPPOPolicy
from policies.rollout_buffer import CompactDictRolloutBuffer

# The seed paper's values (gamma, GAE lambda, Adam lr, clip); the rest follows official MAPPO
# where it suits one CPU (fewer epochs, a few minibatches).
PAPER_DEFAULTS: dict[str, Any] = dict(gamma=0.99, gae_lambda=0.95, learning_rate=3e-4, clip_range=0.2, ent_coef=0.01,
                                      max_grad_norm=10.0, n_epochs=5, vf_coef=1.0)


class MAPPO(PPO):
    """PPO, subclassed only where MAPPO needs it.

    - ``policy`` defaults to :class:`GraphMAPPOPolicy`; one shared policy drives every agent slot
      of a :class:`policies.vec_env.PettingZooVecEnv`, and its critic reads the global ``state``.
    - With the policy's ``value_norm`` (default on), :meth:`train` updates the running return
      statistics, then fits the value head on normalized returns, as official MAPPO does.
    - Before the first epoch, :meth:`train` measures how far the probability ratios of the stored
      actions are from 1 (they must be 1: rollout and training compute the same log-probs) and logs
      it as ``train/initial_ratio_deviation`` (also kept in :attr:`initial_ratio_deviation`).
    - ``learner_threads``: torch threads for :meth:`train` only (rollouts keep the process's
      setting; the env subprocesses are idle while the learner runs). ``None`` leaves it unchanged.
    - ``compact_buffer`` (default on): the rollout buffer stores the voxel maps already pooled the way
      the extractor pools them (:class:`policies.rollout_buffer.CompactDictRolloutBuffer`), once
      per sample instead of once per epoch; the log-probs and values are unchanged.
    """

    def __init__(self, env, policy=GraphMAPPOPolicy, *, learner_threads: Optional[int] = None,
                 compact_buffer: bool = True, **kwargs: Any) -> None:
        self.learner_threads = learner_threads
        self.compact_buffer = compact_buffer
        super().__init__(policy, env, **{**PAPER_DEFAULTS, **kwargs})
        self.initial_ratio_deviation = float("nan")

    def _setup_model(self) -> None:
        super()._setup_model()
        fe = getattr(self.policy, "features_extractor", None)
        if (self.compact_buffer and isinstance(self.rollout_buffer, DictRolloutBuffer)
                and getattr(fe, "use_voxels", False) and fe.voxel_pool > 1):
            self.rollout_buffer = CompactDictRolloutBuffer(
                self.n_steps, self.observation_space, self.action_space, device=self.device, gamma=self.gamma,
                gae_lambda=self.gae_lambda, n_envs=self.n_envs,
                transforms={"voxels": (fe.pool_voxels_numpy, fe.pooled_voxel_shape)})

    def _ratio_deviation(self) -> float:
        worst = 0.0
        with torch.no_grad():
            for batch in self.rollout_buffer.get(self.batch_size):
                _, log_prob, _ = self.policy.evaluate_actions(batch.observations, batch.actions)
                worst = max(worst, float((torch.exp(log_prob - batch.old_log_prob) - 1).abs().max()))
        return worst

    def train(self) -> None:
        # env workers idle while the learner runs: give it the cores, then hand them back for rollouts
        before = torch.get_num_threads()
        if self.learner_threads:
            torch.set_num_threads(self.learner_threads)
        try:
            self._train()
        finally:
            torch.set_num_threads(before)

    def _train(self) -> None:
        self.policy.set_training_mode(False)
        self.initial_ratio_deviation = self._ratio_deviation()
        self.logger.record("train/initial_ratio_deviation", self.initial_ratio_deviation)
        policy = self.policy
        if getattr(policy, "use_value_norm", False):
            buf = self.rollout_buffer
            norm = policy.value_normalizer
            norm.update(torch.as_tensor(buf.returns, device=self.device))
            mean, std = (float(v) for v in norm.stats())
            buf.returns = ((buf.returns - mean) / std).astype(np.float32)
            buf.values = ((buf.values - mean) / std).astype(np.float32)
            policy.normalized_values = True
            try:
                super().train()
            finally:
                policy.normalized_values = False
        else:
            super().train()
