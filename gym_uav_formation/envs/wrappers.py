"""Flat-action wrapper for libraries that only take flat spaces (stable-baselines3)."""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium import spaces


def decode_flat_actions(flat: np.ndarray, n_primitives: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat (..., 10) actions -> primitive indices (...,) int64 (rounded, clipped) and refinements (..., 9) float32 (clipped)."""
    flat = np.asarray(flat, dtype=np.float64)
    prim = np.clip(np.rint(flat[..., 0]), 0, n_primitives - 1).astype(np.int64)
    return prim, np.clip(flat[..., 1:], -1.0, 1.0).astype(np.float32)


class FlatActionWrapper(gymnasium.ActionWrapper):
    """Expose the swarm action as one ``Box`` of shape (N, 10): ``[primitive_index, refine (9)]`` per UAV.

    The index column spans ``[0, 14]`` and is rounded to the nearest integer and clipped; the
    refinement columns are clipped to [-1, 1]. Clipping here (not in the env, which rejects
    out-of-range refinements) matches stable-baselines3, which samples unbounded Gaussians and
    sends a clipped copy to ``step``.
    """

    def __init__(self, env: gymnasium.Env) -> None:
        super().__init__(env)
        n = env.action_space["refine"].shape[0]
        self.n_primitives = int(env.action_space["primitive"].nvec[0])
        low = np.tile(np.array([0.0] + [-1.0] * 9, dtype=np.float32), (n, 1))
        high = np.tile(np.array([self.n_primitives - 1.0] + [1.0] * 9, dtype=np.float32), (n, 1))
        self.action_space = spaces.Box(low, high, dtype=np.float32)

    def action(self, action: np.ndarray) -> dict:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"flat action must have shape {self.action_space.shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("flat action contains NaN or inf")
        prim, refine = decode_flat_actions(a, self.n_primitives)
        return {"primitive": prim, "refine": refine}
