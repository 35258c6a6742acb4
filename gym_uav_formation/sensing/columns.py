"""What the rays found, per voxel column, and its projection into the 3-channel image.

Sensor model (both backends). Every image pixel is one column of the window: the voxels
``(0..nx-1, j, k)`` along the heading. It is probed by a two-leg ray:

1. a *lateral leg* from the UAV position to the column's origin on the sensor plane
   (x = 0 of the heading frame). If it is blocked, the sensor cannot see that column at all
   (for example behind a cylinder right beside the UAV, or inside one);
2. a *forward leg* from the column origin along the heading, ``max_range`` long. Its first hit
   is the column's nearest obstacle. A second return gives where that first obstacle ends.

The ground (z < 0) is solid and handled analytically; UAV bodies are not seen (the neighbour
graph carries them). The map is rebuilt from scratch at every scan: it does not persist across
steps, so observations are Markov in the world state.

Channels, all in [0, 1], with ``i_hit = floor(entry / res)`` and ``i_exit = floor(exit / res)``:

=============  ===============================  =============  ==============  =================
channel        obstacle ahead (hit)             free column    blocked column  below ground
=============  ===============================  =============  ==============  =================
0 depth        i_hit / nx                       1              0               0
1 thickness    (i_exit - i_hit + 1) / nx        0              0               1
2 known        (i_hit + 1) / nx                 n_reach / nx   0               1 / nx
=============  ===============================  =============  ==============  =================

Depth is the distance to the near face of the first occupied voxel. Thickness is the number of
voxels the first obstacle fills along the column, clipped to the window. Obstacles behind it are
not counted. Known is the share of voxels observed: those up to and including the first hit,
or all the voxels within reach (``n_reach = ceil(reach / res)``) when nothing is hit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gym_uav_formation.sensing.config import SensorConfig


@dataclass(frozen=True)
class ColumnHits:
    """Per-column ray results, each (N, nz, ny): distances along the forward leg in metres."""

    blocked: np.ndarray  # bool: lateral leg blocked
    entry: np.ndarray  # first hit of the forward leg, inf when none
    exit: np.ndarray  # where that first obstacle ends (inf when no hit)


def ground_rows(positions: np.ndarray, config: SensorConfig) -> np.ndarray:
    """(N, nz) True for window rows below the ground plane z = 0."""
    return (positions[:, 2:3] + config.vertical_offsets[None, :]) < 0.0


def to_channels(hits: ColumnHits, ground: np.ndarray, config: SensorConfig) -> np.ndarray:
    """Project the column results into the ``(N, 3, nz, ny)`` float32 image (see module docstring)."""
    nx, res = config.nx, config.resolution
    reach = config.reach
    n_reach = min(nx, int(np.ceil(reach / res - 1e-9)))
    ground = np.broadcast_to(ground[:, :, None], hits.blocked.shape)
    hit = (hits.entry < reach) & ~hits.blocked & ~ground
    # guard the floor against hits a rounding error short of a voxel boundary
    i_hit = np.clip(np.floor(np.where(hit, hits.entry, 0.0) / res + 1e-9), 0, nx - 1)
    exit_ = np.minimum(np.where(hit, hits.exit, 0.0), config.depth)
    i_exit = np.clip(np.floor(exit_ / res - 1e-9), i_hit, nx - 1)

    out = np.empty((hits.blocked.shape[0], 3) + hits.blocked.shape[1:], dtype=np.float32)
    free = ~hit & ~hits.blocked & ~ground
    out[:, 0] = np.where(hit, i_hit / nx, np.where(free, 1.0, 0.0))
    out[:, 1] = np.where(hit, (i_exit - i_hit + 1) / nx, np.where(ground, 1.0, 0.0))
    out[:, 2] = np.where(hit, (i_hit + 1) / nx, np.where(free, n_reach / nx, np.where(ground, 1.0 / nx, 0.0)))
    return out
