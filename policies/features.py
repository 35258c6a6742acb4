"""Features extractor and MLP extractor of the graph MAPPO policy (SB3's split).

The extractor returns one vector per slot, ``[actor features | critic features]``:

- actor (local information only): ``h_i = [MLP(o_i), m_i, n_i]`` with ``o_i`` the ``self`` vector,
  ``m_i`` the voxel CNN's hidden state (the map is first pooled ``voxel_pool`` times per axis:
  min depth, max thickness, mean known fraction, which keeps the nearest obstacle) and ``n_i`` the
  conflict-aware graph embedding;
- critic (centralized, CTDE): a shared MLP embeds every slot of the global ``state``, the
  embeddings of the live UAVs are mean-pooled, and the pool plus the global tail (target velocity,
  time fraction) form the critic's extra features.

:class:`SplitMlpExtractor` then gives the actor latent from the actor part only, and the critic
latent from both parts (the critic may use local information too; the actor never sees ``state``).
"""

from __future__ import annotations

import gymnasium
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from policies.graph_attention import ConflictAwareGAT
from policies.voxel_encoder import VoxelEncoder

STATE_PER_AGENT = 11  # matches gym_uav_formation.envs.formation_tracking.STATE_PER_AGENT
STATE_TAIL = 4


def _mlp(sizes: list[int], act=nn.Tanh) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), act()]
    return nn.Sequential(*layers)


def pool_voxels(voxels: torch.Tensor, k: int) -> torch.Tensor:
    """Shrink the (B, 3, H, W) map k times per axis, conservatively for safety: the nearest
    depth (min), the thickest column (max) and the mean known fraction of each k x k block."""
    if k <= 1:
        return voxels
    depth = -nn.functional.max_pool2d(-voxels[:, 0:1], k)
    thick = nn.functional.max_pool2d(voxels[:, 1:2], k)
    known = nn.functional.avg_pool2d(voxels[:, 2:3], k)
    return torch.cat([depth, thick, known], dim=1)


class GraphFeaturesExtractor(BaseFeaturesExtractor):
    """Dict observation (``self``, ``voxels``, ``nodes``, ``edges``, ``mask`` and optionally ``state``)."""

    def __init__(self, observation_space: gymnasium.spaces.Dict, self_dim: int = 64, voxel_dim: int = 64,
                 graph_dim: int = 64, critic_dim: int = 64, gat_layers: int = 2, gat_heads: int = 4, beta: float = 0.5,
                 use_voxels: bool = True, voxel_pool: int = 2) -> None:
        spaces = observation_space.spaces
        actor_dim = self_dim + (voxel_dim if use_voxels else 0) + graph_dim
        self.has_state = "state" in spaces
        super().__init__(observation_space, actor_dim + (critic_dim if self.has_state else 0))
        self.actor_dim, self.critic_dim = actor_dim, critic_dim if self.has_state else 0
        self.self_net = _mlp([spaces["self"].shape[0], self_dim, self_dim])
        self.use_voxels = use_voxels
        self.voxel_pool = int(voxel_pool)
        self.voxel_net = VoxelEncoder(in_channels=spaces["voxels"].shape[0], out_dim=voxel_dim) if use_voxels else None
        self.graph_net = ConflictAwareGAT(node_dim=spaces["nodes"].shape[1], hidden_dim=graph_dim, num_layers=gat_layers,
                                          heads=gat_heads, beta=beta)
        if self.has_state:
            n_state = spaces["state"].shape[0]
            self.max_agents = (n_state - STATE_TAIL) // STATE_PER_AGENT
            if self.max_agents * STATE_PER_AGENT + STATE_TAIL != n_state:
                raise ValueError(f"state of size {n_state} is not max_agents * {STATE_PER_AGENT} + {STATE_TAIL}")
            self.slot_net = _mlp([STATE_PER_AGENT, critic_dim, critic_dim])
            self.pool_net = _mlp([critic_dim + STATE_TAIL, critic_dim])

    def actor_features(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        parts = [self.self_net(obs["self"])]
        if self.use_voxels:
            parts.append(self.voxel_net(pool_voxels(obs["voxels"], self.voxel_pool)))
        parts.append(self.graph_net(obs["nodes"], obs["edges"], obs["mask"]))
        return torch.cat(parts, dim=1)

    def critic_features(self, state: torch.Tensor) -> torch.Tensor:
        slots = state[:, : self.max_agents * STATE_PER_AGENT].reshape(-1, self.max_agents, STATE_PER_AGENT)
        alive = slots[..., -1:]  # the alive flag
        emb = self.slot_net(slots) * alive
        pooled = emb.sum(dim=1) / alive.sum(dim=1).clamp(min=1.0)
        return self.pool_net(torch.cat([pooled, state[:, -STATE_TAIL:]], dim=1))

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        actor = self.actor_features(obs)
        if not self.has_state:
            return actor
        return torch.cat([actor, self.critic_features(obs["state"])], dim=1)


class SplitMlpExtractor(nn.Module):
    """SB3 mlp_extractor: the actor reads only the actor part of the features."""

    def __init__(self, actor_dim: int, critic_dim: int, pi: list[int], vf: list[int]) -> None:
        super().__init__()
        self.actor_dim = actor_dim
        self.policy_net = _mlp([actor_dim] + pi)
        self.value_net = _mlp([actor_dim + critic_dim] + vf)
        self.latent_dim_pi = pi[-1] if pi else actor_dim
        self.latent_dim_vf = vf[-1] if vf else actor_dim + critic_dim

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        return self.policy_net(features[:, : self.actor_dim])

    def forward_critic(self, features: torch.Tensor) -> torch.Tensor:
        return self.value_net(features)
