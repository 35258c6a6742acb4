"""PyBullet backend: ``rayTestBatch`` against whatever static bodies the world holds.

It works for any obstacle shape (cylinders, URDF or mesh bodies added later), at the cost of
ray-casting speed. Rays only see bodies in collision group 2, PyBullet's default group for
static bodies; UAVs (group 1) and the ground (group 4, handled analytically) are skipped.
PyBullet accepts at most 16383 rays per batch (a batch of 16384 silently drops its last ray),
so larger scans are split.

Second returns: a forward leg that starts inside a body ignores that body. So a ray from just
past the first hit finds the *next* body's entry, and a ray cast backwards from there (or from
the end of the leg) towards the first hit finds where the first body ends.
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from gym_uav_formation.sensing.columns import ColumnHits
from gym_uav_formation.sensing.config import SensorConfig, heading_axes

MAX_BATCH = 16383
RAY_MASK = 2  # collision group of static obstacles
_EPS = 0.05  # m, step past a surface for the second return (beyond Bullet's ~4 cm shape margin)


def cast(client: int, start: np.ndarray, end: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hit fractions (M,) and body ids (M,) of the rays ``start -> end`` (M, 3); 1.0 and -1 where nothing is hit."""
    frac, body = np.ones(len(start)), np.full(len(start), -1)
    for a in range(0, len(start), MAX_BATCH):
        res = p.rayTestBatch(start[a:a + MAX_BATCH], end[a:a + MAX_BATCH], collisionFilterMask=RAY_MASK, physicsClientId=client)
        body[a:a + len(res)] = [r[0] for r in res]
        frac[a:a + len(res)] = [r[2] for r in res]
    frac[body < 0] = 1.0
    return frac, body


def pybullet_columns(client: int, positions: np.ndarray, heading: np.ndarray, config: SensorConfig,
                     skip: np.ndarray | None = None) -> ColumnHits:
    """Column results by ray casting; ``skip`` (N, nz) rows (below ground) cast no rays."""
    n, nz, ny = positions.shape[0], config.nz, config.ny
    fwd, left = heading_axes(heading)
    y, z = config.lateral_offsets, config.vertical_offsets
    origin = (positions[:, None, None, :] + y[None, None, :, None] * left[:, None, None, :]
              + z[None, :, None, None] * np.array([0.0, 0.0, 1.0]))  # (N, nz, ny, 3)
    shape = (n, nz, ny)
    active = np.ones(shape, dtype=bool) if skip is None else ~np.broadcast_to(skip[:, :, None], shape)
    idx = np.flatnonzero(active)
    o = origin.reshape(-1, 3)[idx]
    f = np.broadcast_to(fwd[:, None, None, :], shape + (3,)).reshape(-1, 3)[idx]
    uav = np.broadcast_to(positions[:, None, None, :], shape + (3,)).reshape(-1, 3)[idx]
    reach = config.reach

    blocked = np.zeros(n * nz * ny, dtype=bool)
    entry = np.full(n * nz * ny, np.inf)
    exit_ = np.full(n * nz * ny, np.inf)
    blocked[idx] = cast(client, uav, o)[0] < 1.0
    frac, first = cast(client, o, o + reach * f)
    seen = frac < 1.0
    e1 = frac[seen] * reach
    entry[idx[seen]] = e1
    # second returns for the columns that hit something
    os_, fs = o[seen], f[seen]
    start = e1 + _EPS
    nxt, nxt_body = cast(client, os_ + start[:, None] * fs, os_ + reach * fs)
    # a report of the first body itself (a start within its margin) is not a next body
    e2 = np.where((nxt < 1.0) & (nxt_body != first[seen]), start + nxt * (reach - start), np.inf)
    back_from = np.minimum(e2 - _EPS, reach)
    back = cast(client, os_ + back_from[:, None] * fs, os_ + e1[:, None] * fs)[0]
    exit_[idx[seen]] = np.where(back < 1.0, back_from - back * (back_from - e1), back_from)
    return ColumnHits(blocked=blocked.reshape(shape), entry=entry.reshape(shape), exit=exit_.reshape(shape))
