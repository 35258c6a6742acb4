"""Analytic backend: exact ray vs vertical-cylinder intersection in numpy, all UAVs at once.

It exploits the geometry: the heading frame is gravity aligned, so every forward leg is
horizontal and meets a vertical cylinder exactly where its 2D line meets the circle, at any
height below the top. The 2D chords are computed once per (UAV, column of y, cylinder) and shared
by all ``nz`` rows; the height test only compares the row's altitude with the cylinder top.
Lateral legs lie in the vertical plane x = 0 of the heading frame; their 2D crossing interval
with each circle is shared by all rows too, and the row only decides whether the leg's
altitude range over that interval meets ``[0, height]``. Cylinders that cannot reach the
window are culled per UAV first.
"""

from __future__ import annotations

import numpy as np

from gym_uav_formation.sensing.columns import ColumnHits
from gym_uav_formation.sensing.config import SensorConfig, heading_axes
from gym_uav_formation.sim.obstacles import CylinderField


def _cull(field: CylinderField, positions: np.ndarray, heading: np.ndarray, config: SensorConfig):
    """Per-UAV candidate cylinders in the heading frame, padded: cx, cy, r, h (N, M) and valid."""
    n = positions.shape[0]
    if len(field) == 0:
        z = np.zeros((n, 1))
        return z + 1e9, z, z, z, np.zeros((n, 1), dtype=bool)
    fwd, left = heading_axes(heading)
    d = field.xy[None] - positions[:, None, :2]  # (N, K, 2)
    cx = d[..., 0] * fwd[:, None, 0] + d[..., 1] * fwd[:, None, 1]
    cy = d[..., 0] * left[:, None, 0] + d[..., 1] * left[:, None, 1]
    r, h = field.radius[None], field.height[None]
    bottom = positions[:, 2:3] - config.height / 2
    near = (cx > -r) & (cx < config.reach + r) & (np.abs(cy) < config.width / 2 + r) & (h >= bottom)
    m = max(1, int(near.sum(axis=1).max()))
    order = np.argsort(~near, axis=1, kind="stable")[:, :m]
    valid = np.take_along_axis(near, order, axis=1)
    take = lambda a: np.take_along_axis(np.broadcast_to(a, near.shape), order, axis=1)  # noqa: E731
    cx, cy, r, h = take(cx), take(cy), take(r), take(h)
    return np.where(valid, cx, 1e9), cy, np.where(valid, r, 0.0), h, valid


def analytic_columns(field: CylinderField, positions: np.ndarray, heading: np.ndarray, config: SensorConfig) -> ColumnHits:
    """Column results for UAVs at ``positions`` (N, 3) with ``heading`` (N,) rad."""
    cx, cy, r, h, valid = _cull(field, positions, heading, config)
    y = config.lateral_offsets  # (ny,)
    zrow = positions[:, 2:3] + config.vertical_offsets[None]  # (N, nz) altitude of each row
    # cylinder covers the row's altitude: (N, M, nz)
    covers = (zrow[:, None, :] >= 0.0) & (zrow[:, None, :] <= h[:, :, None]) & valid[:, :, None]

    # forward legs: horizontal lines y = y_j from x = 0
    dy = y[None, None, :] - cy[:, :, None]  # (N, M, ny)
    s2 = r[:, :, None] ** 2 - dy**2
    chord = np.sqrt(np.maximum(s2, 0.0))
    entry = cx[:, :, None] - chord
    exit_ = cx[:, :, None] + chord
    ahead = (s2 > 0) & (entry >= 0.0) & (entry < config.reach)  # a leg starting inside ignores that body
    cand = np.where(covers[:, :, :, None] & ahead[:, :, None, :], entry[:, :, None, :], np.inf)  # (N, M, nz, ny)
    first = np.argmin(cand, axis=1)[:, None]
    entry_min = np.take_along_axis(cand, first, axis=1)[:, 0]
    exit_first = np.take_along_axis(np.broadcast_to(exit_[:, :, None, :], cand.shape), first, axis=1)[:, 0]
    exit_first = np.where(np.isfinite(entry_min), exit_first, np.inf)

    # lateral legs: from the UAV (t = 0) to (0, y_j, z_k) (t = 1) in the plane x = 0
    sl2 = r**2 - cx**2  # (N, M)
    sl = np.sqrt(np.maximum(sl2, 0.0))
    lo = (cy - sl)[:, :, None] / y[None, None, :]
    hi = (cy + sl)[:, :, None] / y[None, None, :]
    t0 = np.maximum(np.minimum(lo, hi), 0.0)
    t1 = np.minimum(np.maximum(lo, hi), 1.0)
    crosses = (sl2 > 0)[:, :, None] & (t0 < t1)  # (N, M, ny)
    zrel = config.vertical_offsets  # (nz,)
    pz = positions[:, 2][:, None, None, None]
    za = pz + t0[:, :, None, :] * zrel[None, None, :, None]  # altitude at the interval ends (N, M, nz, ny)
    zb = pz + t1[:, :, None, :] * zrel[None, None, :, None]
    meets = (np.maximum(za, zb) >= 0.0) & (np.minimum(za, zb) <= h[:, :, None, None])
    blocked = np.any(crosses[:, :, None, :] & meets & valid[:, :, None, None], axis=1)
    return ColumnHits(blocked=blocked, entry=entry_min, exit=exit_first)
