"""Analytic Euclidean signed distance field (ESDF) of a cylinder field and the ground.

This is the ``d(p)`` of the paper's obstacle reward (Sec. IV.E) and of the obstacle-distance
metric. Everything is pure, vectorized NumPy; lengths are in metres.

Geometry
--------
Each obstacle row ``(x, y, radius, height)`` of a
:class:`~gym_uav_formation.sim.obstacles.CylinderField` is a *solid* vertical cylinder
``{(px, py, pz): ||(px, py) - (x, y)|| <= radius, 0 <= pz <= height}``. Its distance is that of
a solid with a flat top, so above the top rim the radial and vertical offsets combine as
``sqrt(dr**2 + dz**2)`` (the rim is a circle, not a corner of two planes).

``ground=True`` adds the half-space ``z <= 0`` as an obstacle (distance ``z``). A cylinder then
stands *on* a solid, so its bottom disc is no longer a surface: the cylinder is treated as
extending below ground (only its side and top are surfaces). Above ground this changes nothing;
inside a cylinder it means the depth is measured to the side or the top, never to the ground.
With ``ground=False`` the bottom disc at ``z = 0`` is a surface like the top.

The field value is the minimum over the obstacles (union of solids). It is the exact Euclidean
signed distance everywhere outside the obstacles and inside any solid that overlaps no other
one. Where solids overlap (two intersecting cylinders, or below ground under a cylinder with
``ground=True``) the value is still negative but its magnitude is a lower bound of the true depth.

Sign convention: positive outside, zero on a surface, negative inside. The gradient is the unit
vector along which the distance grows fastest, i.e. the outward normal of the nearest surface
point (outside: ``(p - nearest point) / d``). It is undefined on the medial axis (for instance
the cylinder axis, or points equidistant from two obstacles); there a deterministic choice is
returned, still of unit norm: the radial direction ``+x`` on a cylinder axis, the lowest
cylinder index among equidistant cylinders, and a cylinder rather than the ground on a tie.

An empty field with ``ground=False`` (or no obstacle within ``cull``) gives ``+inf`` and a zero
gradient, matching :meth:`CylinderField.horizontal_clearance`.

Culling
-------
``cull=c`` ignores, per point, every cylinder whose *horizontal* surface gap
``||p_xy - c_xy|| - radius`` exceeds ``c`` metres. Since the distance to such a cylinder is at
least its gap, the result is still exact wherever it is ``<= c``; elsewhere it is ``> c``
(possibly ``inf``). Candidates are found with a sort along ``x`` and ``searchsorted``, so culling
costs ``O(M * candidates)`` rather than ``O(M * K)``.

Shapes
------
``points`` is ``(..., 3)``; distances come back as ``(...)`` and gradients as ``(..., 3)``.
"""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np

from gym_uav_formation.sim.obstacles import CylinderField

__all__ = ["signed_distance", "signed_distance_and_gradient", "cylinder_signed_distance"]

#: Largest number of (point, cylinder) pairs evaluated at once by the dense path.
_CHUNK_PAIRS = 1 << 18  # (point, cylinder) pairs per chunk: bounds the temporaries to ~30 MB


def _as_points(points: np.ndarray) -> Tuple[np.ndarray, Tuple[int, ...]]:
    pts = np.asarray(points, dtype=np.float64)
    if pts.shape[-1:] != (3,):
        raise ValueError(f"points must have shape (..., 3), got {pts.shape}")
    return pts.reshape(-1, 3), pts.shape[:-1]


def _as_field(field: Optional[CylinderField]) -> np.ndarray:
    if field is None:
        return np.zeros((0, 4))
    if isinstance(field, CylinderField):
        return field.data
    return CylinderField(np.asarray(field, dtype=np.float64)).data


def _kernel(x, y, z, cx, cy, r, h, bottom: bool, grad: bool):
    """Signed distance (and gradient) of points to solid cylinders, by broadcasting.

    ``x, y, z`` and ``cx, cy, r, h`` are arrays broadcastable to a common shape ``S``.
    Returns ``sdf`` of shape ``S`` and, when ``grad``, ``(gx, gy, gz)`` each of shape ``S``.
    """
    ex = x - cx
    ey = y - cy
    rho = np.hypot(ex, ey)
    dr = rho - r
    if bottom:
        half = 0.5 * h
        rel = z - half
        dz = np.abs(rel) - half
        sz = np.where(rel < 0.0, -1.0, 1.0)
    else:  # semi-infinite downwards: only the top is a horizontal surface
        dz = z - h
        sz = None
    pr = np.maximum(dr, 0.0)
    pz = np.maximum(dz, 0.0)
    outside = np.hypot(pr, pz)
    sdf = np.minimum(np.maximum(dr, dz), 0.0) + outside
    if not grad:
        return sdf, None
    on_axis = rho <= 0.0
    safe = np.where(on_axis, 1.0, rho)
    ux = np.where(on_axis, 1.0, ex / safe)
    uy = np.where(on_axis, 0.0, ey / safe)
    corner = (dr > 0.0) & (dz > 0.0)
    safe_out = np.where(corner, outside, 1.0)
    wr = np.where(corner, pr / safe_out, (dr >= dz).astype(np.float64))
    wz = np.where(corner, pz / safe_out, (dr < dz).astype(np.float64))
    if sz is not None:
        wz = wz * sz
    return sdf, (wr * ux, wr * uy, np.broadcast_to(wz, sdf.shape) * 1.0)


def _dense(pts: np.ndarray, cyl: np.ndarray, bottom: bool, grad: bool):
    m = pts.shape[0]
    k = cyl.shape[0]
    d = np.full(m, np.inf)
    g = np.zeros((m, 3)) if grad else None
    step = max(1, _CHUNK_PAIRS // max(k, 1))
    for s in range(0, m, step):
        p = pts[s : s + step]
        sdf, gr = _kernel(p[:, 0:1], p[:, 1:2], p[:, 2:3], cyl[None, :, 0], cyl[None, :, 1], cyl[None, :, 2], cyl[None, :, 3], bottom, grad)
        j = np.argmin(sdf, axis=1)
        rows = np.arange(p.shape[0])
        d[s : s + step] = sdf[rows, j]
        if grad:
            g[s : s + step] = np.stack([c[rows, j] for c in gr], axis=-1)
    return d, g


def _culled(pts: np.ndarray, cyl: np.ndarray, cull: float, bottom: bool, grad: bool):
    m = pts.shape[0]
    d = np.full(m, np.inf)
    g = np.zeros((m, 3)) if grad else None
    order = np.argsort(cyl[:, 0], kind="stable")
    cs = cyl[order]
    reach = cull + cs[:, 2].max()
    lo = np.searchsorted(cs[:, 0], pts[:, 0] - reach, side="left")
    hi = np.searchsorted(cs[:, 0], pts[:, 0] + reach, side="right")
    counts = hi - lo
    total = int(counts.sum())
    if total == 0:
        return d, g
    pi = np.repeat(np.arange(m), counts)
    offs = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    ci = np.repeat(lo, counts) + offs
    gap = np.hypot(pts[pi, 0] - cs[ci, 0], pts[pi, 1] - cs[ci, 1]) - cs[ci, 2]
    keep = gap <= cull
    pi, ci = pi[keep], ci[keep]
    if pi.size == 0:
        return d, g
    p, c = pts[pi], cs[ci]
    sdf, gr = _kernel(p[:, 0], p[:, 1], p[:, 2], c[:, 0], c[:, 1], c[:, 2], c[:, 3], bottom, grad)
    # per point, the pair with the smallest distance; ties -> smallest original cylinder index
    srt = np.lexsort((order[ci], sdf, pi))
    first = np.ones(srt.size, dtype=bool)
    first[1:] = pi[srt][1:] != pi[srt][:-1]
    best = srt[first]
    d[pi[best]] = sdf[best]
    if grad:
        g[pi[best]] = np.stack([comp[best] for comp in gr], axis=-1)
    return d, g


def _evaluate(points, field, ground: bool, cull: Optional[float], grad: bool):
    pts, shape = _as_points(points)
    cyl = _as_field(field)
    if cull is not None and not cull >= 0:
        raise ValueError(f"cull must be None or a non-negative distance in metres, got {cull}")
    bottom = not ground
    if cyl.shape[0] == 0 or pts.shape[0] == 0:
        d = np.full(pts.shape[0], np.inf)
        g = np.zeros((pts.shape[0], 3)) if grad else None
    elif cull is None:
        d, g = _dense(pts, cyl, bottom, grad)
    else:
        d, g = _culled(pts, cyl, float(cull), bottom, grad)
    if ground:
        below = pts[:, 2] < d
        d = np.where(below, pts[:, 2], d)
        if grad:
            g[below] = (0.0, 0.0, 1.0)
    return d.reshape(shape), (g.reshape(shape + (3,)) if grad else None)


def signed_distance(
    points: np.ndarray,
    field: Optional[CylinderField],
    ground: bool = True,
    cull: Optional[float] = None,
) -> np.ndarray:
    """Signed Euclidean distance (m) from ``points`` to the nearest obstacle.

    Parameters
    ----------
    points : array ``(..., 3)``
        Query points ``(x, y, z)`` in metres (world frame, ``z`` up, ground at ``z = 0``).
    field : CylinderField, ``(K, 4)`` rows, or None
        The cylinders; ``None`` or an empty field means no cylinder.
    ground : bool
        Include the ground half-space ``z <= 0`` as an obstacle (see module docstring).
    cull : float or None
        Ignore cylinders whose horizontal surface gap exceeds ``cull`` metres (exact where the
        result is ``<= cull``). ``None`` evaluates every cylinder.

    Returns
    -------
    array ``(...)``
        Negative inside an obstacle, ``+inf`` where there is no obstacle at all.
    """
    return _evaluate(points, field, ground, cull, grad=False)[0]


def signed_distance_and_gradient(
    points: np.ndarray,
    field: Optional[CylinderField],
    ground: bool = True,
    cull: Optional[float] = None,
) -> Tuple[np.ndarray, np.ndarray]:
    """Signed distance ``(...)`` (m) and its spatial gradient ``(..., 3)`` (unitless, unit norm).

    Same arguments as :func:`signed_distance`. The gradient is the outward normal of the nearest
    obstacle surface; on the medial axis a deterministic unit vector is chosen, and where there
    is no obstacle (distance ``inf``) the gradient is zero.
    """
    return _evaluate(points, field, ground, cull, grad=True)


def cylinder_signed_distance(points: np.ndarray, field: Optional[CylinderField], ground: bool = True) -> np.ndarray:
    """Signed distance of every point to every cylinder separately, ``(..., K)`` (m).

    ``ground`` only selects how the cylinder bottoms are modelled (see module docstring); the
    ground plane itself is not a column. Useful for per-obstacle analysis and for tests.
    """
    pts, shape = _as_points(points)
    cyl = _as_field(field)
    sdf, _ = _kernel(pts[:, 0:1], pts[:, 1:2], pts[:, 2:3], cyl[None, :, 0], cyl[None, :, 1], cyl[None, :, 2], cyl[None, :, 3], not ground, False)
    return sdf.reshape(shape + (cyl.shape[0],))
