"""Analytic backend: exact ray vs vertical-cylinder intersection in numpy, all UAVs at once.

It exploits the geometry: the heading frame is gravity aligned, so every forward leg is
horizontal and meets a vertical cylinder exactly where its 2D line meets the circle, at any
height below the top. The 2D chords are computed once per (UAV, column of y, cylinder) and shared
by all ``nz`` rows; the height test only compares the row's altitude with the cylinder top.
Lateral legs lie in the vertical plane x = 0 of the heading frame; their 2D crossing interval
with each circle is shared by all rows too, and the rows a cylinder blocks form one interval.
Both parts therefore work on (UAV, cylinder, column) arrays and reduce over rows with running
minima or difference arrays, never on a full (UAV, cylinder, row, column) tensor. Cylinders
that cannot reach the window are culled per UAV first.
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

    # forward legs: horizontal lines y = y_j from x = 0
    dy = y[None, None, :] - cy[:, :, None]  # (N, M, ny)
    s2 = r[:, :, None] ** 2 - dy**2
    chord = np.sqrt(np.maximum(s2, 0.0))
    entry = cx[:, :, None] - chord
    exit_ = cx[:, :, None] + chord
    ahead = (s2 > 0) & (entry >= 0.0) & (entry < config.reach) & valid[:, :, None]  # a leg starting inside ignores that body
    cand = np.where(ahead, entry, np.inf)
    # Rows run from the top down, so cylinder m covers the rows k >= kstart[m] (altitude <= its top).
    # Scatter each cylinder's chord to its first row, then a running minimum down the rows gives
    # every row's nearest cylinder without an (N, M, nz, ny) tensor.
    nz = zrow.shape[1]
    n_idx = np.arange(len(positions))
    kstart = nz - np.sum(zrow[:, None, :] <= h[:, :, None], axis=2)  # (N, M), nz when above the window
    first = np.full((len(positions), nz + 1, len(y)), np.inf)
    first_exit = np.full_like(first, np.inf)
    for m in range(cand.shape[1]):
        rows = first[n_idx, kstart[:, m]]
        better = cand[:, m] < rows
        first[n_idx, kstart[:, m]] = np.where(better, cand[:, m], rows)
        first_exit[n_idx, kstart[:, m]] = np.where(better, exit_[:, m], first_exit[n_idx, kstart[:, m]])
    first, first_exit = first[:, :nz], first_exit[:, :nz]
    entry_min = np.minimum.accumulate(first, axis=1)
    src = np.maximum.accumulate(np.where(np.isfinite(first) & (first <= entry_min), np.arange(nz)[None, :, None], 0), axis=1)
    exit_first = np.where(np.isfinite(entry_min), np.take_along_axis(first_exit, src, axis=1), np.inf)
    below = zrow < 0.0  # rows under the ground: solid, handled by the projection
    entry_min[below], exit_first[below] = np.inf, np.inf

    # lateral legs: from the UAV (t = 0) to (0, y_j, z_k) (t = 1) in the plane x = 0
    sl2 = r**2 - cx**2  # (N, M)
    sl = np.sqrt(np.maximum(sl2, 0.0))
    lo = (cy - sl)[:, :, None] / y[None, None, :]
    hi = (cy + sl)[:, :, None] / y[None, None, :]
    t0 = np.maximum(np.minimum(lo, hi), 0.0)
    t1 = np.minimum(np.maximum(lo, hi), 1.0)
    crosses = (sl2 > 0)[:, :, None] & (t0 < t1)  # (N, M, ny)
    # Along a leg the altitude is linear in t, so the rows whose leg meets [0, h] over [t0, t1] form
    # one interval of z offsets: zrel in [-pz / t0, (h - pz) / t0] when h >= pz, and
    # [-pz / t0, (h - pz) / t1] when the UAV flies above the top. Mark those row intervals per
    # (cylinder, column) with a difference array instead of an (N, M, nz, ny) tensor.
    pz = positions[:, 2][:, None, None]
    hh = h[:, :, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        z_lo = np.where(t0 > 0, -pz / t0, -np.inf)
        z_hi = np.where(hh >= pz, np.where(t0 > 0, (hh - pz) / t0, np.inf), (hh - pz) / t1)
    res, half = config.resolution, config.height / 2
    # rows are ordered by decreasing offset: zrel_k = half - (k + 0.5) res
    k_a = np.clip(np.ceil((half - z_hi) / res - 0.5 - 1e-9), 0, nz).astype(np.int64)
    k_b = np.clip(np.floor((half - z_lo) / res - 0.5 + 1e-9) + 1, 0, nz).astype(np.int64)
    hit = crosses & valid[:, :, None] & (k_a < k_b)
    diff = np.zeros((len(positions), nz + 1, len(y)), dtype=np.int32)
    cols = np.arange(len(y))[None, :]
    for m in range(hit.shape[1]):
        w = hit[:, m].astype(np.int32)
        diff[n_idx[:, None], k_a[:, m], cols] += w
        diff[n_idx[:, None], k_b[:, m], cols] -= w
    blocked = np.cumsum(diff, axis=1)[:, :nz] > 0
    return ColumnHits(blocked=blocked, entry=entry_min, exit=exit_first)
