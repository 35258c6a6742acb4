"""MAPPO on stable-baselines3: PPO with the graph policy, ValueNorm and a log-prob consistency check."""

from __future__ import annotations

from typing import Any, Optional

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import DictRolloutBuffer

from policies.anchor import AnchorPhase
from policies.policy import GUIDANCE_KEYS, GraphMAPPOPolicy, as_mask_config, mask_config_fields
from policies.rollout_buffer import CompactDictRolloutBuffer

# The seed paper's values (gamma, GAE lambda, Adam lr, clip); the rest follows official MAPPO
# where it suits one CPU (fewer epochs, a few minibatches).
PAPER_DEFAULTS: dict[str, Any] = dict(gamma=0.99, gae_lambda=0.95, learning_rate=3e-4, clip_range=0.2, ent_coef=0.01,
                                      max_grad_norm=10.0, n_epochs=5, vf_coef=1.0)

VALUE_NORM_RESTARTS = ("", "keep-values", "keep-weights")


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
    - ``critic_warmup`` (agent-steps, default 0): while ``num_timesteps`` is below it, only the
      critic's own modules learn (the state encoder, the value MLP and head); the actor and the
      shared observation encoders stay as they are. For a warm start from imitation: PPO's
      advantages come from the critic, and a critic fitted to another policy's returns would pull
      the imitated actor off course in the first updates.
    - ``actor_lr_scale`` (default 1): the optimizer gets two parameter groups, the critic's own
      modules at the learning rate and everything else (actor and shared encoders) at
      ``actor_lr_scale`` times it. For fine-tuning a sharp imitated policy, whose log-probabilities
      move fast, next to a critic that must catch up. With 1 there is one group, as SB3 builds it.
    - ``anchor`` (default None): a :class:`policies.anchor.AnchorPhase` run after every PPO update
      (not during the critic warm-up); it pulls the actor back towards its teacher (the warm start)
      and logs ``train/anchor_kl`` (before) and ``train/anchor_kl_after``. It is not saved with
      the model: a resumed run passes it again (``examples/train_mappo.py --anchor``).
    - ``value_norm_restart`` (default ``""``, off): the first update restarts the ValueNorm statistics from
      its rollout's returns (:meth:`policies.value_norm.ValueNorm.restart`), then clears itself (a checkpoint
      saved after it does not restart again). ``"keep-values"`` rescales the value head so that the critic's
      de-normalized values are unchanged (PopArt); ``"keep-weights"`` leaves the head as it is, so its values
      move to the new mean and their spread shrinks or grows with the new std. For fine-tuning a checkpoint
      whose statistics come from returns long past; pair it with ``critic_warmup``. Why two: the shipped
      checkpoint's critic is mostly noise on its own policy's returns (values spread 40 against the returns' 8-19,
      ``policies/pretrained/campaign/critic_diagnostic.md``); keeping its values keeps that noise, keeping its
      weights shrinks it by the ratio of the stds.
    - The policy records the training env's ``mask_config`` (:attr:`GraphMAPPOPolicy.mask_config`,
      saved with the checkpoint), also when a checkpoint is loaded onto a new env: the mask the
      policy is deployed with is the one it was last trained with. The same for the env's
      ``guidance_size_weight`` and ``guidance_size_scale`` (:attr:`GraphMAPPOPolicy.guidance_size_weight`).
    """

    def __init__(self, env, policy=GraphMAPPOPolicy, *, learner_threads: Optional[int] = None,
                 compact_buffer: bool = True, critic_warmup: int = 0, actor_lr_scale: float = 1.0,
                 anchor: Optional[AnchorPhase] = None, value_norm_restart: str = "", **kwargs: Any) -> None:
        if not (0.0 < actor_lr_scale <= 1e3):
            raise ValueError(f"actor_lr_scale must be > 0, got {actor_lr_scale!r}")
        self.actor_lr_scale = float(actor_lr_scale)
        self.learner_threads = learner_threads
        self.critic_warmup = int(critic_warmup)
        self.compact_buffer = compact_buffer
        self.anchor = anchor
        if value_norm_restart not in VALUE_NORM_RESTARTS:
            raise ValueError(f"value_norm_restart must be one of {VALUE_NORM_RESTARTS}, got {value_norm_restart!r}")
        self.value_norm_restart = value_norm_restart
        super().__init__(policy, env, **{**PAPER_DEFAULTS, **kwargs})
        self.initial_ratio_deviation = float("nan")

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "anchor"]

    def _setup_model(self) -> None:
        super()._setup_model()
        if self.env is not None and getattr(self.policy, "masked", False):
            try:
                config = as_mask_config(self.env.get_attr("mask_config", [0])[0])
            except AttributeError:  # an env without the attribute: keep what the policy has
                config = self.policy.mask_config
            self.policy.mask_config = config  # saved through policy_kwargs, which SB3 stores in the zip
            self.policy_kwargs = {**self.policy_kwargs, "mask_config": mask_config_fields(config)}
        if self.env is not None:
            for name in GUIDANCE_KEYS:
                try:
                    value = float(self.env.get_attr(name, [0])[0])
                except AttributeError:  # an env without the attribute: keep what the policy has
                    value = getattr(self.policy, name)
                setattr(self.policy, name, value)
                self.policy_kwargs = {**self.policy_kwargs, name: value}
        if getattr(self, "actor_lr_scale", 1.0) != 1.0:
            critic = self.critic_parameters()
            ids = {id(p) for p in critic}
            rest = [p for p in self.policy.parameters() if id(p) not in ids]
            lr = self.lr_schedule(1)
            self.policy.optimizer = self.policy.optimizer_class(
                [{"params": critic, "lr_scale": 1.0}, {"params": rest, "lr_scale": self.actor_lr_scale}],
                lr=lr, **self.policy.optimizer_kwargs)
        fe = getattr(self.policy, "features_extractor", None)
        if (self.compact_buffer and isinstance(self.rollout_buffer, DictRolloutBuffer)
                and getattr(fe, "use_voxels", False) and fe.voxel_pool > 1):
            self.rollout_buffer = CompactDictRolloutBuffer(
                self.n_steps, self.observation_space, self.action_space, device=self.device, gamma=self.gamma,
                gae_lambda=self.gae_lambda, n_envs=self.n_envs,
                transforms={"voxels": (fe.pool_voxels_numpy, fe.pooled_voxel_shape)})

    @classmethod
    def from_weights(cls, path: str, env, policy_overrides: Optional[dict] = None, keep_progress: bool = False,
                     **kwargs: Any) -> "MAPPO":
        """A new model on ``env`` with the architecture (policy kwargs) and the policy weights of checkpoint ``path``.

        Unlike :meth:`load`, the observation space may differ in entries the networks do not read
        (``primitive_mask``, added after the imitation checkpoint was trained), and the optimizer,
        the step count and the hyperparameters (``kwargs``) start fresh. ``policy_overrides`` update
        the checkpoint's policy kwargs with keywords that add no parameters (``critic_detach``).
        ``keep_progress`` keeps the checkpoint's step count and ``actor_lr_scale`` (the shape of its
        optimizer), so that a PPO ``--resume`` from the new model's saves continues that run (the
        campaign's DAgger stage between PPO chunks); the Adam state still starts empty.
        """
        from stable_baselines3.common.save_util import load_from_zip_file

        data, params, _ = load_from_zip_file(path, device="cpu")
        if keep_progress:
            kwargs = {"actor_lr_scale": data.get("actor_lr_scale", 1.0), **kwargs}
        model = cls(env, device="cpu", policy_kwargs={**data["policy_kwargs"], **(policy_overrides or {})}, **kwargs)
        model.policy.load_state_dict(params["policy"], strict=True)
        if keep_progress:
            model.num_timesteps = int(data.get("num_timesteps", 0))
        return model

    def _ratio_deviation(self) -> float:
        worst = 0.0
        with torch.no_grad():
            for batch in self.rollout_buffer.get(self.batch_size):
                _, log_prob, _ = self.policy.evaluate_actions(batch.observations, batch.actions)
                worst = max(worst, float((torch.exp(log_prob - batch.old_log_prob) - 1).abs().max()))
        return worst

    def _update_learning_rate(self, optimizers) -> None:
        super()._update_learning_rate(optimizers)
        for opt in optimizers if isinstance(optimizers, list) else [optimizers]:
            for group in opt.param_groups:
                group["lr"] *= group.get("lr_scale", 1.0)

    def train(self) -> None:
        # env workers idle while the learner runs: give it the cores, then hand them back for rollouts
        before = torch.get_num_threads()
        if self.learner_threads:
            torch.set_num_threads(self.learner_threads)
        try:
            self._train()
        finally:
            torch.set_num_threads(before)

    def critic_parameters(self) -> list[torch.nn.Parameter]:
        """The parameters only the value loss uses: the state encoder, the value MLP and the value head."""
        fe, mlp = self.policy.features_extractor, self.policy.mlp_extractor
        mods = [getattr(fe, "slot_net", None), getattr(fe, "pool_net", None), mlp.value_net, self.policy.value_net]
        return [p for m in mods if m is not None for p in m.parameters()]

    def _train(self) -> None:
        warm = self.num_timesteps < self.critic_warmup
        self.logger.record("train/critic_warmup", int(warm))
        if not warm:
            self._ppo_train()
            if self.anchor is not None:
                critic = {id(p) for p in self.critic_parameters()}
                actor = [p for p in self.policy.parameters() if id(p) not in critic]
                before_kl, after_kl = self.anchor.run(self.policy, self.rollout_buffer, self.batch_size, actor,
                                                      self.max_grad_norm)
                self.logger.record("train/anchor_kl", before_kl)
                self.logger.record("train/anchor_kl_after", after_kl)
            return None
        critic = {id(p) for p in self.critic_parameters()}
        frozen = [p for p in self.policy.parameters() if id(p) not in critic and p.requires_grad]
        for p in frozen:
            p.requires_grad_(False)
        try:
            self._ppo_train()
        finally:
            for p in frozen:
                p.requires_grad_(True)

    def _ppo_train(self) -> None:
        self.policy.set_training_mode(False)
        self.initial_ratio_deviation = self._ratio_deviation()
        self.logger.record("train/initial_ratio_deviation", self.initial_ratio_deviation)
        policy = self.policy
        if getattr(policy, "use_value_norm", False):
            buf = self.rollout_buffer
            norm = policy.value_normalizer
            returns = torch.as_tensor(buf.returns, device=self.device)
            restart = getattr(self, "value_norm_restart", "")  # older checkpoints lack the attribute
            if restart:
                norm.restart(returns, head=policy.value_net if restart == "keep-values" else None)
                self.value_norm_restart = ""
            else:
                norm.update(returns)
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
