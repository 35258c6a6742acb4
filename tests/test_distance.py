"""Tests of the analytic cylinder-field ESDF against independent references."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gym_uav_formation.distance import cylinder_signed_distance, signed_distance, signed_distance_and_gradient
from gym_uav_formation.sim.obstacles import CylinderField

FIELD = CylinderField.from_rows([(0.0, 0.0, 1.0, 2.0), (4.0, 1.0, 0.5, 4.0), (-3.0, 3.0, 0.8, 1.0), (2.0, -3.0, 0.3, 5.0)])


def _ref_point(p, rows, ground):
    """Scalar reference: nearest point by projection onto the solid (disk x interval), per cylinder."""
    x, y, z = map(float, p)
    best = math.inf
    for cx, cy, r, h in rows:
        zlo = -math.inf if ground else 0.0
        ex, ey = x - cx, y - cy
        rho = math.hypot(ex, ey)
        inside = rho <= r and zlo <= z <= h
        if inside:
            depths = [r - rho, h - z] + ([] if ground else [z])
            val = -min(depths)
        else:
            s = min(1.0, r / rho) if rho > 0 else 0.0
            qx, qy = cx + ex * s, cy + ey * s
            qz = min(max(z, zlo), h)
            val = math.sqrt((x - qx) ** 2 + (y - qy) ** 2 + (z - qz) ** 2)
        best = min(best, val)
    if ground:
        best = min(best, z)
    return best


def _surface_samples(row, n_ang=160, n_lin=40):
    """Dense samples of a cylinder's side, top and bottom surfaces, (S, 3)."""
    cx, cy, r, h = row
    ang = np.linspace(0, 2 * np.pi, n_ang, endpoint=False)
    zs = np.linspace(0, h, n_lin)
    side = np.stack(np.broadcast_arrays(cx + r * np.cos(ang)[:, None], cy + r * np.sin(ang)[:, None], zs[None, :]), -1).reshape(-1, 3)
    rad = np.linspace(0, r, n_lin)
    disk = np.stack([cx + rad[:, None] * np.cos(ang)[None], cy + rad[:, None] * np.sin(ang)[None]], -1).reshape(-1, 2)
    top = np.column_stack([disk, np.full(len(disk), h)])
    bottom = np.column_stack([disk, np.zeros(len(disk))])
    return np.vstack([side, top, bottom])


def _random_points(rng, m, lo=(-5, -5, -0.5), hi=(6, 5, 6.5)):
    return rng.uniform(lo, hi, size=(m, 3))


@pytest.mark.parametrize("ground", [True, False])
def test_matches_scalar_reference(ground):
    rng = np.random.default_rng(0)
    pts = _random_points(rng, 600)
    # add points on the axes, on rims, right above tops and inside
    extra = np.array([[0, 0, 1.0], [0, 0, 2.5], [1.0, 0, 2.0], [1.5, 0, 3.0], [4.0, 1.0, 3.9], [-3, 3, 1.2], [0.3, 0.2, 0.1]])
    pts = np.vstack([pts, extra])
    got = signed_distance(pts, FIELD, ground=ground)
    ref = np.array([_ref_point(p, FIELD.data, ground) for p in pts])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)


def test_matches_dense_surface_sampling():
    """Second, geometry-only reference: unsigned distance to sampled surfaces, sign by membership."""
    rng = np.random.default_rng(1)
    pts = _random_points(rng, 300)
    surf = np.vstack([_surface_samples(r) for r in FIELD.data])
    sq = (pts**2).sum(1)[:, None] - 2 * pts @ surf.T + (surf**2).sum(1)[None]
    unsigned = np.sqrt(np.maximum(sq.min(1), 0.0))
    inside = np.zeros(len(pts), bool)
    for cx, cy, r, h in FIELD.data:
        inside |= (np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) <= r) & (pts[:, 2] >= 0) & (pts[:, 2] <= h)
    ref = np.where(inside, -unsigned, unsigned)
    got = signed_distance(pts, FIELD, ground=False)
    # sample spacing: 2 pi r / 160 around, h / 39 along, r / 39 radially -> error below 0.08 m
    assert np.all(np.abs(got - ref) < 0.08)
    np.testing.assert_array_less(np.abs(got) - 1e-6, np.abs(ref))  # sampled surface: never closer


def test_hand_computed_values():
    f = CylinderField.from_rows([(0.0, 0.0, 1.0, 2.0)])
    pts = np.array([
        [4.0, 0.0, 1.0],   # beside: 3
        [0.0, 0.0, 5.0],   # above the axis: 3
        [4.0, 0.0, 6.0],   # above and beside the rim: hypot(3, 4) = 5
        [0.0, 0.5, 1.0],   # inside: depth min(0.5, 1, 1) -> -0.5
        [0.0, 0.0, 1.9],   # inside below the top: -0.1
        [0.0, 0.0, 0.1],   # inside near the bottom: ground=False -> -0.1, ground=True -> top/side: -1.0 vs ground 0.1
        [0.0, 3.0, 0.2],   # near the ground: ground=True -> 0.2
    ])
    np.testing.assert_allclose(signed_distance(pts, f, ground=False), [3, 3, 5, -0.5, -0.1, -0.1, 2.0])
    np.testing.assert_allclose(signed_distance(pts, f, ground=True), [1.0, 3, 5, -0.5, -0.1, -1.0, 0.2])


def test_gradient_unit_norm_and_outward():
    rng = np.random.default_rng(2)
    pts = _random_points(rng, 2000)
    for ground in (True, False):
        d, g = signed_distance_and_gradient(pts, FIELD, ground=ground)
        np.testing.assert_allclose(np.linalg.norm(g, axis=1), 1.0, atol=1e-12)
        np.testing.assert_array_equal(d, signed_distance(pts, FIELD, ground=ground))
        # outside, stepping back along -g by d lands on the surface (d becomes ~0)
        out = d > 1e-3
        on = signed_distance(pts[out] - d[out, None] * g[out], FIELD, ground=ground)
        np.testing.assert_allclose(on, 0.0, atol=1e-9)


def test_gradient_matches_central_differences():
    rng = np.random.default_rng(3)
    pts = _random_points(rng, 3000)
    per = cylinder_signed_distance(pts, FIELD, ground=True)
    allobs = np.column_stack([per, pts[:, 2]])
    srt = np.sort(allobs, axis=1)
    # away from the medial axis: unique nearest obstacle, off the cylinder axes, no inside ties
    ok = srt[:, 1] - srt[:, 0] > 1e-3
    for cx, cy, r, h in FIELD.data:
        rho = np.hypot(pts[:, 0] - cx, pts[:, 1] - cy)
        ok &= rho > 1e-3
        inside = (rho < r) & (pts[:, 2] < h)
        ok &= ~inside | (np.abs((r - rho) - (h - pts[:, 2])) > 1e-3)
    pts = pts[ok]
    assert len(pts) > 2000
    _, g = signed_distance_and_gradient(pts, FIELD, ground=True)
    eps = 1e-6
    fd = np.empty_like(pts)
    for k in range(3):
        e = np.zeros(3)
        e[k] = eps
        fd[:, k] = (signed_distance(pts + e, FIELD) - signed_distance(pts - e, FIELD)) / (2 * eps)
    np.testing.assert_allclose(g, fd, atol=1e-5)


def test_sign_inside_outside():
    rng = np.random.default_rng(4)
    for cx, cy, r, h in FIELD.data:
        a = rng.uniform(0, 2 * np.pi, 200)
        rad = r * np.sqrt(rng.uniform(0.01, 0.98, 200))
        z = rng.uniform(0.02 * h, 0.98 * h, 200)
        inside = np.column_stack([cx + rad * np.cos(a), cy + rad * np.sin(a), z])
        assert np.all(signed_distance(inside, FIELD, ground=False) < 0)
        assert np.all(signed_distance(inside, FIELD, ground=True) < 0)
        above = inside + [0, 0, h]
        above[:, 2] = h + rng.uniform(0.01, 2, 200)
        d = signed_distance(above, FIELD, ground=False)
        assert np.all(d > 0)
    assert np.all(signed_distance(np.array([[50.0, 50.0, -0.1]]), FIELD, ground=True) < 0)


def test_empty_field_and_shapes():
    pts = np.array([[0.0, 0.0, 1.5], [1.0, 2.0, -0.5]])
    np.testing.assert_array_equal(signed_distance(pts, CylinderField(), ground=True), [1.5, -0.5])
    assert np.all(np.isinf(signed_distance(pts, None, ground=False)))
    d, g = signed_distance_and_gradient(pts, CylinderField(), ground=False)
    assert np.all(np.isinf(d)) and np.all(g == 0)
    d, g = signed_distance_and_gradient(pts, CylinderField(), ground=True)
    np.testing.assert_array_equal(g, [[0, 0, 1], [0, 0, 1]])
    # leading dimensions are kept
    grid = np.zeros((4, 5, 3)) + [10.0, 10.0, 1.0]
    d, g = signed_distance_and_gradient(grid, FIELD)
    assert d.shape == (4, 5) and g.shape == (4, 5, 3)
    assert signed_distance(np.zeros((0, 3)), FIELD).shape == (0,)
    with pytest.raises(ValueError):
        signed_distance(np.zeros((3, 2)), FIELD)
    # a raw (K, 4) array works like the field
    np.testing.assert_array_equal(signed_distance(grid, FIELD.data), signed_distance(grid, FIELD))


def test_large_batch_chunked_equals_small():
    rng = np.random.default_rng(5)
    rows = np.column_stack([rng.uniform(0, 100, 100), rng.uniform(-20, 20, 100), rng.uniform(0.3, 0.8, 100), rng.uniform(4, 6, 100)])
    f = CylinderField(rows)
    pts = rng.uniform([0, -20, 0], [100, 20, 7], size=(30000, 3))
    full = signed_distance(pts, f)
    np.testing.assert_array_equal(full[:500], signed_distance(pts[:500], f))


@settings(max_examples=30, deadline=None)
@given(cull=st.floats(0.0, 20.0), seed=st.integers(0, 2**16), ground=st.booleans())
def test_cull_is_exact_within_cull(cull, seed, ground):
    rng = np.random.default_rng(seed)
    rows = np.column_stack([rng.uniform(0, 30, 25), rng.uniform(-10, 10, 25), rng.uniform(0.3, 0.8, 25), rng.uniform(1, 6, 25)])
    f = CylinderField(rows)
    pts = rng.uniform([-5, -12, -0.5], [35, 12, 8], size=(400, 3))
    d, g = signed_distance_and_gradient(pts, f, ground=ground)
    dc, gc = signed_distance_and_gradient(pts, f, ground=ground, cull=cull)
    near = d <= cull
    np.testing.assert_array_equal(dc[near], d[near])
    np.testing.assert_array_equal(gc[near], g[near])
    assert np.all(dc[~near] > cull)
    assert np.all(dc >= d)
