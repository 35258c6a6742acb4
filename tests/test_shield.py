"""The sensing-based collision shield: pure maths against brute force and the true geometry, and its effect."""

from __future__ import annotations

import numpy as np
import pytest

from gym_uav_formation.baselines import FlyAtTargetController
from gym_uav_formation.envs import FormationTrackingEnv
from gym_uav_formation.planning import RefinementBounds, plan_primitives
from gym_uav_formation.planning.primitives import PrimitiveLibrary, heading_rotation
from gym_uav_formation.sensing import SensorConfig, VoxelSensor
from gym_uav_formation.shield import ShieldedController, eroded_depth, point_clearance, primitive_clearance, shield_choice
from gym_uav_formation.sim import World, load_crazyflie

CFG = SensorConfig()


def test_eroded_depth_matches_a_brute_force_min_filter():
    rng = np.random.default_rng(0)
    img = rng.random((2, CFG.nz, CFG.ny))
    margin = 0.25  # 3 cells
    out = eroded_depth(img, CFG, margin)
    r = 3
    for n, k, j in [(0, 0, 0), (1, 10, 57), (0, 49, 99), (1, 25, 3)]:
        block = img[n, max(0, k - r):k + r + 1, max(0, j - r):j + r + 1]
        assert out[n, k, j] == pytest.approx(block.min() * CFG.depth - margin)
    assert np.allclose(eroded_depth(img, CFG, 0.0), img * CFG.depth)


@pytest.mark.parametrize("margin", [0.1, 0.15, 0.35, 0.45, 0.75])  # windows of 3, 5, 9, 11 and 17 cells
def test_eroded_depth_is_exactly_the_brute_force_min_filter_for_every_window(margin):
    rng = np.random.default_rng(1)
    img = rng.random((2, CFG.nz, CFG.ny)).astype(np.float32)
    r = int(np.ceil(margin / CFG.resolution - 1e-9))
    pad = np.pad(img * np.float32(CFG.depth), ((0, 0), (r, r), (r, r)), mode="edge")
    ref = np.stack([pad[:, k:k + CFG.nz, j:j + CFG.ny] for k in range(2 * r + 1) for j in range(2 * r + 1)]).min(axis=0)
    assert np.array_equal(eroded_depth(img, CFG, margin), ref - margin)  # exact: a min rounds nothing


def test_open_far_face_frees_only_the_columns_no_hit_reaches():
    img = np.ones((1, CFG.nz, CFG.ny), np.float32)  # nothing within range
    img[0, 20:25, 40:45] = 0.5  # a face 2.5 m ahead
    margin = 0.25  # 3 cells
    closed, opened = eroded_depth(img, CFG, margin), eroded_depth(img, CFG, margin, open_far_face=True)
    near = np.zeros(img.shape, bool)
    near[0, 17:28, 37:48] = True  # within 3 cells of the face
    assert np.array_equal(opened[near], closed[near])  # the face and its erosion are unchanged
    assert np.all(np.isinf(opened[~near]))  # free columns read open, not range - margin
    assert np.allclose(closed[~near], CFG.depth - margin)


def test_point_clearance_reads_the_right_column_and_treats_outside_as_free():
    depth = np.full((1, CFG.nz, CFG.ny), 5.0)
    depth[0, 20, 30] = 2.0  # the column at z = 2.5 - 2.05, y = 5 - 3.05
    pts = np.array([[[1.0, 5 - 3.05, 2.5 - 2.05], [1.0, 0.0, 0.0], [-0.5, 0.0, 0.0], [1.0, 6.0, 0.0]]])
    got = point_clearance(pts, depth, CFG)
    assert got[0, 0] == pytest.approx(1.0)
    assert got[0, 1] == pytest.approx(4.0)
    assert np.isinf(got[0, 2]) and np.isinf(got[0, 3])


def test_shield_choice_keeps_the_preference_order_among_safe_candidates():
    pref = np.array([[3.0, 2.0, 1.0], [3.0, 2.0, 1.0]])
    clear = np.array([[-1.0, 0.5, 2.0], [-1.0, -0.2, -0.5]])
    assert shield_choice(pref, clear).tolist() == [1, 1]  # row 1: none safe -> the clearest


def test_a_cylinder_ahead_blocks_the_straight_primitive_only():
    lib = PrimitiveLibrary()
    with World(1, obstacles=[(3.0, 0.0, 0.6, 10.0)]) as w:
        w.reset(positions=np.array([[0.0, 0.0, 1.5]]))
        vox = VoxelSensor(CFG).scan_at(np.array([[0.0, 0.0, 1.5]]), np.zeros(1), field=w.obstacles, client=w.client_id)
    vel = np.array([[3.0, 0.0, 0.0]])
    cruise = np.zeros((1, lib.n_primitives, 9))
    cruise[..., 3] = 3.0 / RefinementBounds.from_params(library=lib).max_speed  # keep 3 m/s (mean-speed timing)
    clear = primitive_clearance(vel, vox, np.arange(lib.n_primitives), cruise)
    straight = lib.index_of(2, 1)
    assert clear[0, straight] < 0
    assert (clear[0, [lib.index_of(0, 1), lib.index_of(4, 1)]] > 0).all()  # +-60 deg pass beside it


def test_safe_means_clear_of_the_true_cylinders_inside_the_window():
    """Soundness on random scenes: a primitive the shield calls safe keeps > 0.1 m (margin 0.3 m minus
    a voxel) from every cylinder at every sample the sensor could see."""
    rng = np.random.default_rng(1)
    lib, sensor = PrimitiveLibrary(), VoxelSensor(CFG)
    horizon, samples, margin = 1.0, 11, 0.3
    with World(8, obstacles="high", seed=4) as w:
        field = w.obstacles
        for _ in range(3):
            pos = np.column_stack([rng.uniform(10, 90, 8), rng.uniform(5, 35, 8), rng.uniform(1.0, 2.5, 8)])
            pos = pos[field.horizontal_clearance(pos) > 0.5]
            n = len(pos)
            heading = rng.uniform(-np.pi, np.pi, n)
            vel_h = np.column_stack([rng.uniform(0.5, 3.5, n), rng.uniform(-0.5, 0.5, n), np.zeros(n)])
            vox = sensor.scan_at(pos, heading, field=field, client=w.client_id)
            u = rng.uniform(-1, 1, (n, lib.n_primitives, 9))
            clear = primitive_clearance(vel_h, vox, np.arange(lib.n_primitives), u, horizon=horizon, margin=margin,
                                        samples=samples)
            # the same references in the world frame
            traj = plan_primitives(np.zeros((n * 15, 3)), np.repeat(vel_h, 15, 0), np.zeros((n * 15, 3)),
                                   np.tile(np.arange(15), n), u.reshape(-1, 9), np.zeros(n * 15), w.params, library=lib)
            local = traj.evaluate(np.linspace(horizon / samples, horizon, samples)).reshape(samples, n, 15, 3)
            for i in range(n):
                for k in np.flatnonzero(clear[i] > 0):
                    pts = local[:, i, k]
                    seen = (pts[:, 0] >= 0) & (np.abs(pts[:, 1]) <= CFG.width / 2) & (np.abs(pts[:, 2]) <= CFG.height / 2)
                    world_pts = pos[i] + heading_rotation(pts[seen], np.full(seen.sum(), heading[i]))
                    if len(world_pts):
                        assert field.horizontal_clearance(world_pts).min() > 0.1
                        assert world_pts[:, 2].min() > 0.1  # the ground counts as occupied too


def test_an_image_without_a_map_skips_the_obstacle_term():
    """sensing=None gives all-zero voxels (which would read as 'blocked everywhere'): no obstacle check."""
    clear = primitive_clearance(np.array([[2.0, 0, 0]]), np.zeros((1,) + CFG.image_shape), np.arange(15), np.zeros((1, 15, 9)))
    assert np.isinf(clear).all()


def test_bad_settings_raise():
    with pytest.raises(ValueError, match="horizon"):
        ShieldedController(FlyAtTargetController(), horizon=0.0)
    with pytest.raises(ValueError, match="margin"):
        ShieldedController(FlyAtTargetController(), margin=float("nan"))


def test_primitive_clearance_rejects_bad_shapes():
    with pytest.raises(ValueError, match="voxels"):
        primitive_clearance(np.zeros((2, 3)), np.zeros((2, 3, 10, 10)), np.arange(15), np.zeros((2, 15, 9)))
    with pytest.raises(ValueError, match="refine"):
        primitive_clearance(np.zeros((1, 3)), np.zeros((1,) + CFG.image_shape), np.arange(15), np.zeros((1, 14, 9)))


def _collisions(controller, seed: int) -> float:
    env = FormationTrackingEnv("paper-high", dynamics="kinematic", max_steps=40)
    obs, _ = env.reset(seed=seed)
    controller.reset({"env": env})
    while env.agents:
        obs, *_ = env.step(controller.act({a: obs[a] for a in env.agents}))
    m = env.episode_metrics()
    env.close()
    return m["collision_rate_pct"]


def test_shielding_fly_at_target_cuts_its_collisions():
    plain = np.mean([_collisions(FlyAtTargetController(), s) for s in (0, 1)])
    shielded = ShieldedController(FlyAtTargetController())
    guarded = np.mean([_collisions(shielded, s) for s in (0, 1)])
    assert plain > 0.5  # the scene does make the straight flight collide
    assert guarded < 0.5 * plain


def test_a_neighbour_on_a_collision_course_blocks_the_primitives_that_meet_it():
    lib = PrimitiveLibrary()
    vox = np.ones((1,) + CFG.image_shape, np.float32)  # nothing in view
    vel = np.array([[2.0, 0.0, 0.0]])
    prims, u = np.arange(lib.n_primitives), np.zeros((1, lib.n_primitives, 9))
    u[..., 3] = 2.0 / RefinementBounds.from_params(library=lib).max_speed  # keep 2 m/s (mean-speed timing)
    u[0, lib.index_of(4, 1), 0] = -1.0  # the left primitive as a short 0.5 m hop, done within the 0.5 s
    free = primitive_clearance(vel, vox, prims, u)
    assert (free > 0).all()
    # a UAV 2 m ahead flying head-on at 2 m/s: they would meet within 0.5 s going straight
    nb = np.zeros((1, 3, 10))
    nb[0, 0, :6] = [2.0, 0.0, 0.0, -2.0, 0.0, 0.0]
    clear = primitive_clearance(vel, vox, prims, u, neighbours=nb, neighbour_mask=np.array([[1.0, 0.0, 0.0]]))
    straight, left = lib.index_of(2, 1), lib.index_of(4, 1)
    assert clear[0, straight] < 0 < clear[0, left]
    # an independent check of the straight candidate: the closest approach over the first 0.5 s
    t = np.linspace(1.0 / 11, 1.0, 11)
    t = t[t <= 0.5 + 1e-9]
    traj = plan_primitives(np.zeros((1, 3)), vel, np.zeros((1, 3)), np.array([straight]), u[:, straight], np.zeros(1),
                           load_crazyflie(), library=lib)
    own = traj.evaluate(t)[:, 0]
    other = np.array([2.0, 0.0, 0.0]) + np.outer(t, [-2.0, 0.0, 0.0])
    assert clear[0, straight] == pytest.approx(np.linalg.norm(own - other, axis=1).min() - 0.4)
    # padded rows are ignored
    masked = primitive_clearance(vel, vox, prims, u, neighbours=nb, neighbour_mask=np.zeros((1, 3)))
    np.testing.assert_array_equal(masked, free)
