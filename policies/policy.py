"""The graph MAPPO actor-critic policy: SB3's ActorCriticPolicy with our extractor and distribution."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any, Optional

import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn

from gym_uav_formation.action_mask import MaskConfig
from gym_uav_formation.formation.size import check_guidance_size

from policies.distribution import HybridActionDistribution
from policies.features import GraphFeaturesExtractor, SplitMlpExtractor
from policies.value_norm import ValueNorm

MASK_KEY = "primitive_mask"


#: The env keywords of the observed guidance gradient that a policy records and deploys with.
GUIDANCE_KEYS = ("guidance_size_weight", "guidance_size_scale")


def as_mask_config(config: Optional[MaskConfig | dict]) -> Optional[MaskConfig]:
    """A :class:`MaskConfig` from itself, its fields as a dict (how checkpoints store it) or None."""
    if config is None or isinstance(config, MaskConfig):
        return config
    if isinstance(config, dict):
        return MaskConfig(**config)
    raise TypeError(f"mask_config must be a MaskConfig, a dict of its fields or None, got {type(config).__name__}")


def mask_config_fields(config: Optional[MaskConfig]) -> Optional[dict]:
    """How checkpoints store a mask config (policy kwargs): its fields as a dict, or None."""
    return None if config is None else asdict(config)


class GraphMAPPOPolicy(ActorCriticPolicy):
    """Actor: local observation -> hybrid (primitive, refinement) distribution. Critic: local + global state.

    Extra keywords: ``pi``/``vf`` hidden sizes of the split MLP extractor, ``log_std_init``,
    ``entropy_weights`` (categorical, Gaussian), ``value_norm`` (MAPPO's ValueNorm: the value head
    predicts normalized returns, and :meth:`predict_values` returns them de-normalized),
    ``use_primitive_mask`` (default True: when the observation space has the env's ``primitive_mask``
    entry, the primitive categorical is masked with it in rollouts, log-probabilities and entropy;
    see :mod:`policies.distribution`). Checkpoints from spaces without the entry stay unmasked.
    ``critic_detach`` (default False): the value loss does not reach the shared observation
    encoders (:class:`policies.features.SplitMlpExtractor`), so fitting the critic cannot move the
    actor; for fine-tuning a warm start.
    ``mask_config``: the :class:`~gym_uav_formation.action_mask.MaskConfig` (or its fields as a dict)
    of the env that made the masks it was trained with, kept in :attr:`mask_config` and saved with
    the checkpoint, so that deployment computes the same mask (:class:`policies.controllers.PolicyController`).
    :class:`policies.mappo.MAPPO` sets it from its training env; None (checkpoints older than it) means
    the env's own.
    ``guidance_size_weight`` (default 0) and ``guidance_size_scale`` (default 1): the env's keywords of the same
    names this policy is deployed with (the size error's weight in the observed guidance gradient, and the size
    it asks for in multiples of the template's), saved with the checkpoint; MAPPO sets them from its training
    env, and :class:`policies.controllers.PolicyController` asks for them in the envs it flies.
    """

    def __init__(self, observation_space, action_space, lr_schedule, *, pi: Optional[list[int]] = None,
                 vf: Optional[list[int]] = None, log_std_init: float = -0.5, entropy_weights: tuple[float, float] = (1.0, 0.1),
                 value_norm: bool = True, use_primitive_mask: bool = True, critic_detach: bool = False,
                 mask_config: Optional[MaskConfig | dict] = None, guidance_size_weight: float = 0.0,
                 guidance_size_scale: float = 1.0,
                 features_extractor_kwargs: Optional[dict] = None, **kwargs: Any) -> None:
        self.mask_config = as_mask_config(mask_config)
        self.guidance_size_weight, self.guidance_size_scale = check_guidance_size(guidance_size_weight, guidance_size_scale)
        self._critic_detach = bool(critic_detach)
        self._pi, self._vf = pi or [128], vf or [128]
        self._use_primitive_mask = bool(use_primitive_mask)
        self.masked = self._use_primitive_mask and MASK_KEY in getattr(observation_space, "spaces", {})
        self._log_std_init, self._entropy_weights = log_std_init, entropy_weights
        self.use_value_norm = value_norm
        self.normalized_values = False  # True while MAPPO.train() compares values in normalized space
        kwargs.setdefault("ortho_init", True)
        super().__init__(observation_space, action_space, lr_schedule, features_extractor_class=GraphFeaturesExtractor,
                         features_extractor_kwargs=features_extractor_kwargs or {}, share_features_extractor=True, **kwargs)

    def _build_mlp_extractor(self) -> None:
        fe = self.features_extractor
        self.mlp_extractor = SplitMlpExtractor(fe.actor_dim, fe.critic_dim, self._pi, self._vf,
                                               detach_actor_features=self._critic_detach)

    def _build(self, lr_schedule) -> None:
        self._build_mlp_extractor()
        n_prim = int(self.action_space.high[0]) + 1
        self.action_dist = HybridActionDistribution(n_primitives=n_prim, refine_dim=self.action_space.shape[0] - 1,
                                                    entropy_weights=self._entropy_weights)
        self.action_net, self.primitive_embedding, self.refine_net, self.log_std = self.action_dist.proba_distribution_net(
            latent_dim=self.mlp_extractor.latent_dim_pi, log_std_init=self._log_std_init)
        self.value_net = nn.Linear(self.mlp_extractor.latent_dim_vf, 1)
        self.value_normalizer = ValueNorm()
        if self.ortho_init:
            for module, gain in ((self.features_extractor, 2 ** 0.5), (self.mlp_extractor, 2 ** 0.5), (self.value_net, 1.0)):
                module.apply(lambda m, g=gain: self.init_weights(m, gain=g))
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    def _get_action_dist_from_latent(self, latent_pi: torch.Tensor,
                                     primitive_mask: Optional[torch.Tensor] = None) -> HybridActionDistribution:
        return self.action_dist.proba_distribution(self.action_net(latent_pi), latent_pi, primitive_mask)

    def primitive_mask_of(self, obs) -> Optional[torch.Tensor]:
        """The ``primitive_mask`` entry of a batch of observations, or None when this policy is unmasked."""
        return obs[MASK_KEY] if self.masked else None

    # SB3's three entry points, with the mask passed to the distribution
    def forward(self, obs, deterministic: bool = False):
        latent_pi, latent_vf = self.mlp_extractor(self.extract_features(obs))
        values = self.value_net(latent_vf)
        distribution = self._get_action_dist_from_latent(latent_pi, self.primitive_mask_of(obs))
        actions = distribution.get_actions(deterministic=deterministic)
        log_prob = distribution.log_prob(actions)
        return actions.reshape((-1, *self.action_space.shape)), self._denorm(values), log_prob

    def evaluate_actions(self, obs, actions):
        latent_pi, latent_vf = self.mlp_extractor(self.extract_features(obs))
        distribution = self._get_action_dist_from_latent(latent_pi, self.primitive_mask_of(obs))
        return self._denorm(self.value_net(latent_vf)), distribution.log_prob(actions), distribution.entropy()

    def get_distribution(self, obs) -> HybridActionDistribution:
        latent_pi = self.mlp_extractor.forward_actor(self.extract_features(obs))
        return self._get_action_dist_from_latent(latent_pi, self.primitive_mask_of(obs))

    def _denorm(self, values: torch.Tensor) -> torch.Tensor:
        if self.use_value_norm and not self.normalized_values:
            return self.value_normalizer.denormalize(values)
        return values

    def predict_values(self, obs) -> torch.Tensor:
        return self._denorm(super().predict_values(obs))

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(pi=self._pi, vf=self._vf, log_std_init=self._log_std_init, entropy_weights=self._entropy_weights,
                    value_norm=self.use_value_norm, use_primitive_mask=self._use_primitive_mask,
                    critic_detach=self._critic_detach,
                    mask_config=mask_config_fields(self.mask_config), guidance_size_weight=self.guidance_size_weight, guidance_size_scale=self.guidance_size_scale)
        for key in ("features_extractor_class", "share_features_extractor", "use_sde", "squash_output", "full_std",
                    "use_expln", "sde_net_arch", "log_std_init_"):
            data.pop(key, None)
        return data
