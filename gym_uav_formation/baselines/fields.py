"""Vectorized geometry the classical baselines share: slots, obstacle and neighbour repulsion."""

from __future__ import annotations

import numpy as np


def cylinder_offsets(pos: np.ndarray, field: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal surface gaps (N, K) [m] and outward unit normals (N, K, 3) of every cylinder.

    ``field`` rows are ``(x, y, radius, height)``. Cylinders the UAV flies above get an infinite gap.
    """
    if len(field) == 0:
        return np.full((len(pos), 0), np.inf), np.zeros((len(pos), 0, 3))
    d = pos[:, None, :2] - field[None, :, :2]
    r = np.linalg.norm(d, axis=-1)
    normal = np.zeros(d.shape[:2] + (3,))
    normal[..., :2] = d / np.maximum(r, 1e-9)[..., None]
    gap = r - field[None, :, 2]
    gap = np.where(pos[:, None, 2] > field[None, :, 3], np.inf, gap)
    return gap, normal


def obstacle_repulsion(pos: np.ndarray, field: np.ndarray, influence: float, gain: float,
                       goal_distance: np.ndarray | None = None, max_push: float = 4.0) -> np.ndarray:
    """Improved-APF repulsion (N, 3) [m/s] from cylinders within ``influence`` metres of surface gap.

    ``gain * (1/rho - 1/rho0) / rho^2`` along the outward normal (Khatib), multiplied by
    ``min(1, goal_distance / rho0)`` as in Ge and Cui's improved field, so the repulsion fades
    when the goal itself sits near an obstacle (the goal-nonreachable problem).
    """
    gap, normal = cylinder_offsets(pos, field)
    rho = np.maximum(gap, 0.05)
    mag = np.where(gap < influence, gain * (1.0 / rho - 1.0 / influence) / rho**2, 0.0)
    if goal_distance is not None:
        mag = mag * np.minimum(1.0, goal_distance / influence)[:, None]
    push = np.einsum("nk,nkc->nc", mag, normal)
    norm = np.linalg.norm(push, axis=1, keepdims=True)
    return push * np.minimum(1.0, max_push / np.maximum(norm, 1e-9))


def neighbour_repulsion(pos: np.ndarray, alive: np.ndarray, safe_distance: float, gain: float) -> np.ndarray:
    """Pairwise push (N, 3) [m/s] between live UAVs closer than ``safe_distance``, linear in the overlap."""
    d = pos[:, None] - pos[None]  # p_i - p_j
    r = np.linalg.norm(d, axis=-1) + np.eye(len(pos)) * 1e9
    close = (r < safe_distance) & alive[None] & alive[:, None]
    mag = np.where(close, gain * (safe_distance - r) / safe_distance, 0.0)
    return np.einsum("ij,ijc->ic", mag, d / r[..., None])


def clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    """Rows of ``v`` scaled down to at most ``limit`` in norm."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v * np.minimum(1.0, limit / np.maximum(n, 1e-9))
