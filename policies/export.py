"""A deterministic actor for deployment: plain tensors in, (primitive, refinement) out, TorchScript-able."""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from policies.distribution import apply_primitive_mask

KEYS = ("self", "voxels", "nodes", "edges", "mask", "primitive_mask")


class DeterministicActor(nn.Module):
    """The trained policy's actor path only (no critic, no global state): most likely primitive, mean refinement.

    The last input is the ``primitive_mask`` (B, K): the most likely *allowed* primitive is taken, as
    :class:`policies.controllers.PolicyController` does (rows that allow nothing are unmasked). Pass
    ones to ignore it.
    """

    def __init__(self, policy) -> None:
        super().__init__()
        self.features = policy.features_extractor
        self.policy_net = policy.mlp_extractor.policy_net
        self.action_net = policy.action_net
        self.embedding = policy.primitive_embedding
        self.refine_net = policy.refine_net

    def forward(self, own: torch.Tensor, voxels: torch.Tensor, nodes: torch.Tensor, edges: torch.Tensor,
                mask: torch.Tensor, primitive_mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        obs = {"self": own, "voxels": voxels, "nodes": nodes, "edges": edges, "mask": mask}
        latent = self.policy_net(self.features.actor_features(obs))
        k = torch.argmax(apply_primitive_mask(self.action_net(latent), primitive_mask), dim=-1)
        refine = self.refine_net(torch.cat([self.embedding(k), latent], dim=-1))
        return k, refine


def example_inputs(policy, batch: int = 6) -> tuple[torch.Tensor, ...]:
    spaces = policy.observation_space.spaces
    n_prim = policy.action_dist.n_primitives
    return tuple(torch.rand((batch,) + spaces[k].shape) for k in KEYS[:-1]) + (torch.ones(batch, n_prim),)


def export_torchscript(policy, path: str | Path, batch: int = 6) -> torch.jit.ScriptModule:
    """Trace and freeze the deterministic actor; the file loads with ``torch.jit.load`` alone."""
    actor = DeterministicActor(policy).eval()
    with torch.no_grad():
        traced = torch.jit.freeze(torch.jit.trace(actor, example_inputs(policy, batch)))
    traced.save(str(path))
    return traced
