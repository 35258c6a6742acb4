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

from typing import Optional

import gymnasium
import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from policies.graph_attention import ConflictAwareGAT, real_rows
from policies.voxel_encoder import VoxelEncoder

STATE_PER_AGENT = 11  # matches gym_uav_formation.envs.formation_tracking.STATE_PER_AGENT
STATE_TAIL = 4

#: Voxel front ends by name: the map's pooling factor (per axis, before the CNN) and the
#: :class:`VoxelEncoder` keywords. "paper" is the original encoder (the default, so checkpoints
#: saved without a preset load as they were); "light" is the throughput work's option
#: (``train_mappo.py --voxel-preset light``; README, "Policies and MAPPO"): a 4x-pooled 13 x 25 map
#: and a narrower CNN, about 3x cheaper to train per sample, with the same block structure
#: (multi-dilation stem, depthwise-separable residual stages, squeeze-excitation).
VOXEL_PRESETS: dict[str, dict] = {
    "paper": dict(pool=2, encoder={}),
    "light": dict(pool=4, encoder=dict(stem_branch_channels=4, stem_channels=8, stage_channels=(16, 32, 64))),
}


def _mlp(sizes: list[int], act=nn.Tanh) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), act()]
    return nn.Sequential(*layers)


def pool_voxels(voxels: torch.Tensor, k: int) -> torch.Tensor:
    """Shrink the (B, 3, H, W) map k times per axis, conservatively for safety: the nearest
    depth (min), the thickest column (max) and the mean known fraction of each k x k block.

    Blocks at the far edges may be partial (``ceil(H / k) x ceil(W / k)`` outputs), so no row or
    column of the map is dropped: 50 x 100 gives 25 x 50 for k = 2 and 13 x 25 for k = 4."""
    if k <= 1:
        return voxels
    h, w = int(voxels.shape[-2]), int(voxels.shape[-1])
    if h % k or w % k:
        return _pool_voxels_ceil(voxels, k)
    # whole blocks: elementwise ops over the k*k strided views, 3-4x faster than the pooling
    # kernels on small batches, and the same numbers (the mean sums in avg_pool2d's row-major order)
    views = [voxels[:, :, i::k, j::k] for i in range(k) for j in range(k)]
    depth, thick, known = views[0][:, 0:1], views[0][:, 1:2], views[0][:, 2:3]
    for v in views[1:]:
        depth = torch.minimum(depth, v[:, 0:1])
        thick = torch.maximum(thick, v[:, 1:2])
        known = known + v[:, 2:3]
    return torch.cat([depth, thick, known / (k * k)], dim=1)


def _pool_voxels_ceil(voxels: torch.Tensor, k: int) -> torch.Tensor:
    """:func:`pool_voxels` with the pooling kernels (``ceil_mode``: partial edge blocks)."""
    depth = -nn.functional.max_pool2d(-voxels[:, 0:1], k, ceil_mode=True)
    thick = nn.functional.max_pool2d(voxels[:, 1:2], k, ceil_mode=True)
    known = nn.functional.avg_pool2d(voxels[:, 2:3], k, ceil_mode=True)
    return torch.cat([depth, thick, known], dim=1)


class GraphFeaturesExtractor(BaseFeaturesExtractor):
    """Dict observation (``self``, ``voxels``, ``nodes``, ``edges``, ``mask`` and optionally ``state``)."""

    def __init__(self, observation_space: gymnasium.spaces.Dict, self_dim: int = 64, voxel_dim: int = 64,
                 graph_dim: int = 64, critic_dim: int = 64, gat_layers: int = 2, gat_heads: int = 4, beta: float = 0.5,
                 use_voxels: bool = True, voxel_pool: Optional[int] = None, voxel_preset: str = "paper",
                 voxel_kwargs: Optional[dict] = None) -> None:
        spaces = observation_space.spaces
        actor_dim = self_dim + (voxel_dim if use_voxels else 0) + graph_dim
        self.has_state = "state" in spaces
        super().__init__(observation_space, actor_dim + (critic_dim if self.has_state else 0))
        self.actor_dim, self.critic_dim = actor_dim, critic_dim if self.has_state else 0
        self.self_net = _mlp([spaces["self"].shape[0], self_dim, self_dim])
        self.use_voxels = use_voxels
        if voxel_preset not in VOXEL_PRESETS:
            raise ValueError(f"voxel_preset must be one of {sorted(VOXEL_PRESETS)}, got {voxel_preset!r}")
        preset = VOXEL_PRESETS[voxel_preset]
        self.voxel_pool = int(preset["pool"] if voxel_pool is None else voxel_pool)
        self._raw_voxel_shape = tuple(int(d) for d in spaces["voxels"].shape)
        enc_kwargs = {**preset["encoder"], **(voxel_kwargs or {})}
        self.voxel_net = (VoxelEncoder(in_channels=spaces["voxels"].shape[0], out_dim=voxel_dim, **enc_kwargs)
                          if use_voxels else None)
        self.graph_net = ConflictAwareGAT(node_dim=spaces["nodes"].shape[1], hidden_dim=graph_dim, num_layers=gat_layers,
                                          heads=gat_heads, beta=beta)
        if self.has_state:
            n_state = spaces["state"].shape[0]
            self.max_agents = (n_state - STATE_TAIL) // STATE_PER_AGENT
            if self.max_agents * STATE_PER_AGENT + STATE_TAIL != n_state:
                raise ValueError(f"state of size {n_state} is not max_agents * {STATE_PER_AGENT} + {STATE_TAIL}")
            self.slot_net = _mlp([STATE_PER_AGENT, critic_dim, critic_dim])
            self.pool_net = _mlp([critic_dim + STATE_TAIL, critic_dim])

    @property
    def pooled_voxel_shape(self) -> tuple[int, int, int]:
        """Per-sample shape of the voxel map after :func:`pool_voxels` (what the CNN reads)."""
        c, h, w = self._raw_voxel_shape
        k = max(self.voxel_pool, 1)
        return (c, -(-h // k), -(-w // k))

    def pool_voxels_numpy(self, voxels: np.ndarray) -> np.ndarray:
        """The extractor's pooling on an ``(n, C, H, W)`` array: what a compact rollout buffer stores."""
        with torch.no_grad():
            return pool_voxels(torch.as_tensor(voxels), self.voxel_pool).numpy()

    def _voxel_input(self, voxels: torch.Tensor) -> torch.Tensor:
        # raw maps (rollouts) are pooled here; maps a compact rollout buffer already pooled pass as they are
        if tuple(voxels.shape[1:]) == self._raw_voxel_shape:
            return pool_voxels(voxels, self.voxel_pool)
        if tuple(voxels.shape[1:]) == self.pooled_voxel_shape:
            return voxels
        raise ValueError(f"voxels of shape {tuple(voxels.shape[1:])}: expected the raw {self._raw_voxel_shape} "
                         f"or the pooled {self.pooled_voxel_shape}")

    def actor_features(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        parts = [self.self_net(obs["self"])]
        if self.use_voxels:
            parts.append(self.voxel_net(self._voxel_input(obs["voxels"])))
        parts.append(self.graph_net(obs["nodes"], obs["edges"], obs["mask"]))
        return torch.cat(parts, dim=1)

    def critic_features(self, state: torch.Tensor) -> torch.Tensor:
        slots = state[:, : self.max_agents * STATE_PER_AGENT].reshape(-1, self.max_agents, STATE_PER_AGENT)
        slots = slots[:, : real_rows(slots[..., -1])]  # dead or unused slots are masked out below anyway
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
    """SB3 mlp_extractor: the actor reads only the actor part of the features.

    With ``detach_actor_features`` the critic reads the actor part through ``detach()``: the value
    loss then trains only the critic's own modules, and the observation encoders learn from the
    policy loss alone, as with official MAPPO's separate actor and critic networks.
    """

    def __init__(self, actor_dim: int, critic_dim: int, pi: list[int], vf: list[int],
                 detach_actor_features: bool = False) -> None:
        super().__init__()
        self.actor_dim = actor_dim
        self.detach_actor_features = bool(detach_actor_features)
        self.policy_net = _mlp([actor_dim] + pi)
        self.value_net = _mlp([actor_dim + critic_dim] + vf)
        self.latent_dim_pi = pi[-1] if pi else actor_dim
        self.latent_dim_vf = vf[-1] if vf else actor_dim + critic_dim

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        return self.policy_net(features[:, : self.actor_dim])

    def forward_critic(self, features: torch.Tensor) -> torch.Tensor:
        if self.detach_actor_features:
            features = torch.cat([features[:, : self.actor_dim].detach(), features[:, self.actor_dim:]], dim=1)
        return self.value_net(features)
