"""Voxel sensing: exact geometry, frames, both backends agreeing, and bad configuration."""

import numpy as np
import pybullet as p
import pytest

from gym_uav_formation.sensing import SensorConfig, VoxelSensor
from gym_uav_formation.sensing.pybullet_rays import MAX_BATCH, cast
from gym_uav_formation.sim import CylinderField, World

CFG = SensorConfig()
ANALYTIC = VoxelSensor(CFG)
PYBULLET = VoxelSensor(SensorConfig(backend="pybullet"))
UAV = np.array([[0.0, 0.0, 3.0]])  # high enough that no window row is below ground
EAST = np.zeros(1)


def scan(field, pos=UAV, heading=EAST, sensor=ANALYTIC):
    return sensor.scan_at(pos, heading, field=CylinderField.from_rows(field) if isinstance(field, list) else field)[0]


def test_empty_world():
    img = scan([])
    assert img.shape == (3, 50, 100) and img.dtype == np.float32
    np.testing.assert_array_equal(img[0], 1.0)  # depth: free
    np.testing.assert_array_equal(img[1], 0.0)  # thickness
    np.testing.assert_array_equal(img[2], 1.0)  # everything within reach is observed free


def test_ground_rows_are_solid():
    img = scan([], pos=np.array([[0.0, 0.0, 1.5]]))
    below = 1.5 + CFG.vertical_offsets < 0  # the bottom 10 rows
    assert below.sum() == 10 and below[-10:].all()
    np.testing.assert_array_equal(img[0, below], 0.0)
    np.testing.assert_array_equal(img[1, below], 1.0)
    np.testing.assert_allclose(img[2, below], 1 / 50)
    np.testing.assert_array_equal(img[0, ~below], 1.0)


def test_single_cylinder_depth_width_and_shadow():
    cx, cy, r, h = 3.0, 0.3, 0.5, 4.0
    img = scan([(cx, cy, r, h)])
    y = CFG.lateral_offsets
    dy = y - cy
    covered = np.abs(dy) < r
    assert covered.sum() == 10  # a 1 m wide cylinder spans 10 columns of 0.1 m
    rows = 3.0 + CFG.vertical_offsets <= h  # rows below the top
    entry = cx - np.sqrt(np.maximum(r**2 - dy**2, 0))
    expected = np.floor(entry / 0.1) / 50
    for k in np.flatnonzero(rows):
        np.testing.assert_allclose(img[0, k, covered], expected[covered], atol=1 / 50 + 1e-6)  # within one voxel
        np.testing.assert_array_equal(img[0, k, ~covered], 1.0)
        # the columns behind it are only partly known, and the cylinder fills its chord
        assert np.all(img[2, k, covered] < 1.0) and np.all(img[2, k, covered] > 0.4)
        chord = 2 * np.sqrt(r**2 - dy[covered] ** 2)
        np.testing.assert_allclose(img[1, k, covered], chord / 5.0, atol=2 / 50 + 1e-6)
    # above the top it sees nothing
    np.testing.assert_array_equal(img[0, ~rows], 1.0)
    # the left-right layout: cy > 0 is to the left, so the hit columns sit left of centre
    assert np.flatnonzero(covered).mean() < 49.5


def test_rotating_the_heading_rotates_what_it_sees():
    rng = np.random.default_rng(0)
    rows = np.column_stack([rng.uniform(0.5, 5, 8), rng.uniform(-5, 5, 8), rng.uniform(0.2, 0.6, 8), rng.uniform(2, 6, 8)])
    base = scan(rows.tolist())
    for ang in (0.7, -2.0, np.pi):
        c, s = np.cos(ang), np.sin(ang)
        rot = rows.copy()
        rot[:, 0], rot[:, 1] = c * rows[:, 0] - s * rows[:, 1], s * rows[:, 0] + c * rows[:, 1]
        turned = scan(rot.tolist(), heading=np.array([ang]))
        mismatch = np.abs(turned - base) > 1 / 50 + 1e-6
        assert mismatch.mean() < 0.002  # only rounding at voxel boundaries may differ
        assert np.abs(turned - base).max(axis=0)[~mismatch.any(axis=0)].max() <= 1 / 50 + 1e-6


def test_cylinder_behind_is_not_seen():
    np.testing.assert_array_equal(scan([(-3.0, 0.0, 0.5, 5.0)]), scan([]))
    np.testing.assert_array_equal(scan([(3.0, 0.0, 0.5, 5.0)], heading=np.array([np.pi])), scan([]))


def test_cylinder_beside_blocks_the_view_beyond_it():
    img = scan([(0.0, 2.0, 0.5, 6.0)])
    y = CFG.lateral_offsets
    beyond = y > 1.5 + 0.05
    np.testing.assert_array_equal(img[2][:, beyond], 0.0)  # unknown: the sensor cannot see past it
    np.testing.assert_array_equal(img[2][:, y < 1.4], 1.0)  # the near side stays visible


def test_max_range():
    cfg = SensorConfig(max_range=3.0)
    img = VoxelSensor(cfg).scan_at(UAV, EAST, field=CylinderField.from_rows([(4.0, 0.0, 0.5, 5.0)]))[0]
    np.testing.assert_array_equal(img[0], 1.0)
    np.testing.assert_allclose(img[2], 30 / 50)


@pytest.mark.parametrize("sensor", [ANALYTIC, PYBULLET], ids=["analytic", "pybullet"])
def test_output_dtype_shape_range(sensor):
    with World(4, obstacles="high", seed=3) as w:
        rng = np.random.default_rng(1)
        pos = np.column_stack([rng.uniform(5, 95, 4), rng.uniform(-18, 18, 4), rng.uniform(0.2, 3.0, 4)])
        img = sensor.scan_at(pos, rng.uniform(-4, 4, 4), field=w.obstacles, client=w.client_id)
        assert img.shape == (4, 3, 50, 100) and img.dtype == np.float32
        assert np.all(np.isfinite(img)) and img.min() >= 0.0 and img.max() <= 1.0
        # the channels are consistent: hit columns are partly known, free ones fully
        hit = (img[:, 0] < 1) & (img[:, 2] > 1 / 50)
        assert np.all(img[:, 2][hit] <= img[:, 0][hit] + 1 / 50 + 1e-6)
        # the world's own scan uses its state
        assert sensor.scan(w).shape == (4, 3, 50, 100)


def _near_degenerate(field, pos, heading, cfg, tol=0.01):
    """(N, nz, ny) pixels whose rays pass within tol of a cylinder's side or top, or of the ground."""
    fwd = np.stack([np.cos(heading), np.sin(heading)], -1)
    left = np.stack([-np.sin(heading), np.cos(heading)], -1)
    d = field.xy[None] - pos[:, None, :2]
    cx, cy = (d * fwd[:, None]).sum(-1)[..., None], (d * left[:, None]).sum(-1)[..., None]  # (N, K, 1)
    r, h = field.radius[None, :, None], field.height[None, :, None]
    y, z = cfg.lateral_offsets[None, None], pos[:, None, 2:3] + cfg.vertical_offsets[None, None]
    dy = np.abs(y - cy)
    side = (np.abs(dy - r) < tol) & (cx > -r) & (cx < cfg.depth + r)  # forward leg grazing (N, K, ny)
    # lateral leg grazing: the column lies beyond a cylinder that the plane x = 0 barely touches
    lateral = (np.abs(np.abs(cx) - r) < tol) & (np.sign(y) == np.sign(cy)) & (np.abs(y) > np.abs(cy) - r - tol)
    crosses = ((dy < r + tol) & (cx > -r)) | ((np.abs(cx) < r + tol) & (np.sign(y) == np.sign(cy)) & (np.abs(y) > np.abs(cy) - r - tol))
    # rows near the top of a cylinder the column's legs meet (the lateral leg is sloped: widen by its drop)
    top = np.abs(z - h) < tol
    slope = (np.abs(cx) < r + tol)[:, :, None, :] & crosses[:, :, None, :]
    bad = (side | lateral)[:, :, None, :] | (top[..., None] & crosses[:, :, None, :])
    # sloped lateral legs may cross a top anywhere between the UAV's altitude and the row's
    between = (np.minimum(z, pos[:, None, 2:3]) <= h + tol) & (np.maximum(z, pos[:, None, 2:3]) >= h - tol)
    bad |= between[..., None] & slope
    return bad.any(axis=1) | (np.abs(z[:, 0]) < tol)[:, :, None]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_backends_agree(seed):
    rng = np.random.default_rng(seed)
    with World(6, obstacles=["low", "medium", "high"][seed], seed=seed) as w:
        pos = np.column_stack([rng.uniform(8, 92, 6), rng.uniform(-16, 16, 6), rng.uniform(0.3, 3.0, 6)])
        heading = rng.uniform(-np.pi, np.pi, 6)
        a = ANALYTIC.scan_at(pos, heading, field=w.obstacles)
        b = PYBULLET.scan_at(pos, heading, client=w.client_id)
        grazing = _near_degenerate(w.obstacles, pos, heading, CFG)
        assert grazing.mean() < 0.1  # the comparison covers most of the image
        ok = ~grazing
        voxel = 1 / 50 + 1e-6
        assert np.abs(a[:, 0] - b[:, 0])[ok].max() <= voxel  # depth within one voxel
        assert np.abs(a[:, 1] - b[:, 1])[ok].max() <= 2 * voxel  # thickness: two rounded ends
        assert np.abs(a[:, 2] - b[:, 2])[ok].max() <= voxel  # known masks match (up to the rounded hit voxel)
        np.testing.assert_array_equal(a[:, 2][ok] == 0, b[:, 2][ok] == 0)  # blocked columns identical
        assert (np.abs(a - b) <= voxel).mean() > 0.995  # grazing pixels included


def test_pybullet_ignores_uavs_and_sees_any_static_body():
    with World(2, obstacles="none") as w:
        w.reset(positions=[[0.0, 0.0, 3.0], [2.0, 0.0, 3.0]])  # UAV 1 sits right ahead of UAV 0
        empty = PYBULLET.scan_at(UAV, EAST, client=w.client_id)[0]
        np.testing.assert_array_equal(empty, scan([]))
        box = p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.5, 0.5, 0.5], physicsClientId=w.client_id)
        p.createMultiBody(0, box, basePosition=[3.0, 0.0, 3.0], physicsClientId=w.client_id)
        img = PYBULLET.scan_at(UAV, EAST, client=w.client_id)[0]
        seen = img[0] < 1
        assert seen.sum() == 100  # a 1 m cube covers 10 x 10 pixels
        np.testing.assert_allclose(img[0][seen], 25 / 50)  # its face at x = 2.5 m
        np.testing.assert_allclose(img[1][seen], 10 / 50)  # 1 m thick


def test_ray_batches_beyond_the_pybullet_limit():
    with World(1, obstacles=[(5.0, 0.0, 1.0, 10.0)]) as w:
        m = 2 * MAX_BATCH + 5
        start = np.column_stack([np.zeros(m), np.linspace(-0.5, 0.5, m), np.full(m, 2.0)])
        frac, body = cast(w.client_id, start, start + [10.0, 0.0, 0.0])
        assert np.all(body == w.obstacle_ids[0])
        assert np.all(frac < 1.0)  # no ray dropped, including the last of each batch
        np.testing.assert_allclose(frac * 10, 5.0 - np.sqrt(1 - start[:, 1] ** 2), atol=0.01)


def test_bad_configuration_and_input():
    for kw, msg in [({"depth": 0.0}, "depth"), ({"width": -1.0}, "width"), ({"height": 4.95}, "does not divide"),
                    ({"resolution": 0.0}, "resolution"), ({"resolution": 0.3}, "does not divide"),
                    ({"max_range": -1.0}, "max_range"), ({"backend": "lidar"}, "backend")]:
        with pytest.raises(ValueError, match=msg):
            SensorConfig(**kw)
    assert SensorConfig(depth=2.0, width=4.0, height=2.0, resolution=0.2).image_shape == (3, 10, 20)
    field = CylinderField()
    with pytest.raises(ValueError, match="positions"):
        ANALYTIC.scan_at(np.zeros((2, 2)), np.zeros(2), field=field)
    with pytest.raises(ValueError, match="headings"):
        ANALYTIC.scan_at(np.zeros((2, 3)), np.zeros(3), field=field)
    with pytest.raises(ValueError, match="finite"):
        ANALYTIC.scan_at(np.full((1, 3), np.nan), np.zeros(1), field=field)
    with pytest.raises(ValueError, match="obstacle field"):
        ANALYTIC.scan_at(UAV, EAST)
    with pytest.raises(ValueError, match="client"):
        PYBULLET.scan_at(UAV, EAST)


def test_heading_follows_velocity_and_falls_back_to_yaw():
    from gym_uav_formation.sensing import sensor_heading

    vel = np.array([[1.0, 1.0, 0.0], [0.1, 0.0, 0.0], [0.0, -2.0, 5.0]])
    np.testing.assert_allclose(sensor_heading(vel, np.array([0.5, 0.5, 0.5])), [np.pi / 4, 0.5, -np.pi / 2])
