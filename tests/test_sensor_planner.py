"""The sensor planner: the slot planner whose obstacle cost reads each UAV's own voxel map."""

from __future__ import annotations

import numpy as np
import pytest

from gym_uav_formation.baselines import (
    FlyAtTargetController,
    LocalPlannerController,
    PrimitiveMapper,
    SensorMapper,
    SensorPlannerController,
    SlotPlannerController,
)
from gym_uav_formation.envs import FormationTrackingEnv
from gym_uav_formation.planning import heading_rotation, plan_primitives
from gym_uav_formation.sim.obstacles import CylinderField


def _env(**kw) -> FormationTrackingEnv:
    base = dict(dynamics="kinematic", max_steps=40)
    base.update(kw)
    return FormationTrackingEnv("paper-low", **base)


def _info(env, seed=0) -> dict:
    return {"env": env, "num_uavs": env.num_uavs, "agents": list(env.agents), "seed": seed}


def test_sensor_overlap_against_a_hand_computed_wall():
    """A flat wall 2 m ahead in every UAV's depth map: a point 1.8 m ahead misses the 0.4 m margin by 0.2 m,
    one 1 m ahead is clear, one 0.5 m behind the sensor plane is blocked only with ``behind``."""
    env = _env()
    env.reset(seed=0)
    n = env.num_uavs
    depth_m = 2.0
    voxels = np.zeros((n,) + env.sensor_config.image_shape, dtype=np.float32)
    voxels[:, 0] = depth_m / env.sensor_config.depth  # depth channel, normalised
    rel = np.array([[1.8, 0.0, 0.0], [1.0, 0.5, 0.0], [-0.5, 0.0, 0.0], [9.0, 0.0, 0.0]])  # heading frame; the last is past the window
    pos = env.world.state.pos
    heading = env.headings()
    world = pos[None, :, None] + heading_rotation(np.broadcast_to(rel[None, None], (1, n, 4, 3)).reshape(-1, 3),
                                                  np.repeat(heading, 4)).reshape(1, n, 4, 3)
    pts = np.repeat(world, 8, axis=0)  # T = 8 samples, all at the same points
    times = np.linspace(0.25, 2.0, 8)
    for behind, expect in ((None, [8 * 0.2 ** 2, 0.0, 0.0, 0.0]), (0.3, [8 * 0.2 ** 2, 0.0, 8 * 0.2 ** 2, 0.0])):
        m = SensorMapper(env, sensor_margin=0.4, behind=behind)
        m.voxels = voxels
        got = m._obstacle_overlap(times, pts, pos)
        np.testing.assert_allclose(got, np.broadcast_to(expect, (n, 4)), rtol=1e-5, atol=1e-9)
    m.voxels = np.zeros_like(voxels)  # no map at all (a dead UAV, sensing off): nothing to check
    assert np.all(m._obstacle_overlap(times, pts, pos) == 0)
    env.close()


def test_coasting_continues_at_the_terminal_velocity():
    """Past a segment's end the checked points continue at v(T) (a finite difference of the quintic) instead of holding."""
    env = _env()
    env.reset(seed=1)
    s, n = env.world.state, env.num_uavs
    traj = plan_primitives(s.pos, s.vel, env.last_acceleration, np.full(n, 7), np.tile([-1.0, 0, 0, 0.3, 0, 0, 0, 0, 0], (n, 1)),
                           env.headings(), env.world.params, **env.planner_kwargs)
    horizon = 3.0 * float(traj.durations.max())
    hold = PrimitiveMapper(env, check_horizon=horizon)
    coast = PrimitiveMapper(env, check_horizon=horizon, coast=True)
    times, p_hold = hold._check_points(traj, n, 1)
    _, p_coast = coast._check_points(traj, n, 1)
    T = traj.durations
    eps = 1e-5
    v_end = (traj.evaluate(T[None] * np.ones((1, n)))[0] - traj.evaluate((T - eps)[None])[0]) / eps
    for k, t in enumerate(times):
        before = t <= T
        np.testing.assert_allclose(p_coast[k, before, 0], p_hold[k, before, 0])
        expect = p_hold[k, ~before, 0] + (t - T[~before])[:, None] * v_end[~before]
        np.testing.assert_allclose(p_coast[k, ~before, 0], expect, atol=1e-3)
    assert np.all(T < times[-1]) and np.any(np.abs(p_coast[-1] - p_hold[-1]) > 0.1)
    env.close()


def test_sensor_planner_reads_no_map(monkeypatch):
    """A new obstacle map (a cylinder just ahead of every UAV) after the observation changes the slot planner's
    actions, not the sensor planner's."""
    env = _env(obstacle_density="high", max_steps=60)
    obs, _ = env.reset(seed=0)
    ours, theirs = SensorPlannerController(), SlotPlannerController()
    for c in (ours, theirs):
        c.reset(_info(env))
    for _ in range(8):  # into the cylinders
        obs, *_ = env.step(ours.act({a: obs[a] for a in env.agents}))
    live = {a: obs[a] for a in env.agents}
    before = ours.act(live), theirs.act(live)
    s = env.world.state
    ahead = s.pos[:, :2] + 0.9 * s.vel[:, :2] / np.linalg.norm(s.vel[:, :2], axis=1, keepdims=True)
    monkeypatch.setattr(env.world, "obstacles", CylinderField(np.column_stack([ahead, np.full(len(ahead), 0.3),
                                                                                np.full(len(ahead), 5.0)])))
    after = ours.act(live), theirs.act(live)

    def flat(acts):
        return np.concatenate([[a["primitive"], *a["refine"]] for a in acts.values()])

    np.testing.assert_array_equal(flat(before[0]), flat(after[0]))
    assert not np.array_equal(flat(before[1]), flat(after[1]))
    env.close()


@pytest.mark.parametrize("cls", [SensorPlannerController, LocalPlannerController])
def test_sensor_planner_flies_paper_high_clear_of_cylinders(cls):
    """Kinematic paper-high: every UAV survives, and it collides far less than flying straight at the target."""
    def episode(ctrl, seed):
        env = _env(obstacle_density="high", max_steps=60)
        obs, _ = env.reset(seed=seed)
        ctrl.reset(_info(env, seed))
        while env.agents:
            obs, *_ = env.step(ctrl.act({a: obs[a] for a in env.agents}))
        m = env.episode_metrics()
        m["survivors"] = int(env.alive.sum())
        env.close()
        return m

    ours = [episode(cls(), s) for s in (0, 1)]
    naive = [episode(FlyAtTargetController(), s) for s in (0, 1)]
    assert all(m["survivors"] == 6 for m in ours)
    assert np.mean([m["collision_rate_pct"] for m in ours]) < 0.5 * np.mean([m["collision_rate_pct"] for m in naive]) + 1e-9
    assert np.mean([m["tracking_error_m"] for m in ours]) < 0.5


def test_sensor_planner_rejects_bad_settings():
    with pytest.raises(TypeError, match="repulsion"):
        SensorPlannerController(repulsion=1.0)
    for kw in (dict(obstacle_margin=-0.1), dict(behind=float("nan")), dict(check_horizon=0.0)):
        with pytest.raises(ValueError):
            SensorPlannerController(**kw)
    env = _env(sensing=None)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="sensor"):
        SensorPlannerController().reset(_info(env))
    with pytest.raises(TypeError, match="obstacle_margin"):
        SensorMapper(env, obstacle_margin=0.4)
    with pytest.raises(RuntimeError, match="reset"):
        SensorPlannerController().act({})
    with pytest.raises(ValueError, match="env_info"):
        SensorPlannerController().reset({})
    env.close()


@pytest.mark.parametrize("scale_gain", [0.0, 0.5])
def test_local_planner_needs_no_slot_identity(monkeypatch, scale_gain):
    """Rotating the formation template leaves the local planner's goals as they are (the Laplacian error and
    the template's RMS radius are rotation invariant) and moves the slot planner's; its gradient is the
    observation's ``self[9:12]``."""
    env = _env(obstacle_density="high")
    obs, _ = env.reset(seed=2)
    ours, theirs = LocalPlannerController(scale_gain=scale_gain), SlotPlannerController()
    for c in (ours, theirs):
        c.reset(_info(env, 2))
    for _ in range(3):
        obs, *_ = env.step(ours.act({a: obs[a] for a in env.agents}))
    grad = env.formation_gradient()  # what the planner reads
    seen = np.stack([obs[a]["self"][9:12] for a in env.possible_agents])
    np.testing.assert_allclose(heading_rotation(grad, -env.headings()), seen, rtol=1e-4, atol=1e-6)
    before = ours.command(), theirs.command()
    c, sn = np.cos(1.0), np.sin(1.0)
    rot = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
    original = env.schedule.template_at
    monkeypatch.setattr(env.schedule, "template_at", lambda t: original(t) @ rot.T)
    after = ours.command(), theirs.command()
    np.testing.assert_allclose(after[0][1], before[0][1], atol=1e-9)
    assert np.abs(after[1][1] - before[1][1]).max() > 0.1
    with pytest.raises(ValueError, match="shape_gain"):
        LocalPlannerController(shape_gain=-1.0)
    env.close()


def test_centre_candidates_add_each_primitive_along_its_own_direction():
    """With ``centre_candidates`` every primitive's goal-aimed candidates come twice: as before, then with
    zero angle offsets. The search is over a superset, so no primitive's best cost can rise."""
    env = _env()
    obs, _ = env.reset(seed=2)
    n, k = env.num_uavs, env.library.n_primitives
    rng = np.random.default_rng(5)
    direction = rng.normal(size=(n, 3)) * [2.0, 2.0, 0.5]
    goal_vel = rng.normal(size=(n, 3))
    plain = PrimitiveMapper(env, obstacle_margin=0.4, neighbour_margin=0.5)
    both = PrimitiveMapper(env, obstacle_margin=0.4, neighbour_margin=0.5, centre_candidates=True)
    i0, r0 = plain.candidates(direction, goal_vel)
    i1, r1 = both.candidates(direction, goal_vel)
    c = i0.shape[1] // k
    assert i1.shape == (n, 2 * c * k)
    r0, r1 = r0.reshape(n, k, c, 9), r1.reshape(n, k, 2 * c, 9)
    np.testing.assert_array_equal(i1.reshape(n, k, 2 * c), np.broadcast_to(np.arange(k)[None, :, None], (n, k, 2 * c)))
    np.testing.assert_array_equal(r1[:, :, :c], r0)
    np.testing.assert_array_equal(r1[:, :, c:, 1:3], 0.0)
    np.testing.assert_array_equal(r1[:, :, c:, [0, *range(3, 9)]], r0[..., [0, *range(3, 9)]])
    assert np.any(r0[..., 1:3] != 0)
    goal_pos = env.world.state.pos + heading_rotation(direction, env.headings())
    goal_w = heading_rotation(goal_vel, env.headings())
    _, cost0 = plain.per_primitive(goal_pos, goal_w)
    _, cost1 = both.per_primitive(goal_pos, goal_w)
    assert np.all(cost1 <= cost0 + 1e-6)
    env.close()


def test_a_zero_velocity_scale_adds_candidates_that_stop():
    """``velocity_scales=(1, 0.5, 0)``: each goal-aimed candidate also comes with zero terminal velocity,
    the others are unchanged, and no primitive's best cost can rise (the search is over a superset)."""
    env = _env()
    env.reset(seed=4)
    n, k = env.num_uavs, env.library.n_primitives
    rng = np.random.default_rng(7)
    direction, goal_vel = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    two = PrimitiveMapper(env, obstacle_margin=0.4, neighbour_margin=0.5)
    three = PrimitiveMapper(env, obstacle_margin=0.4, neighbour_margin=0.5, velocity_scales=(1.0, 0.5, 0.0))
    _, r2 = two.candidates(direction, goal_vel)
    _, r3 = three.candidates(direction, goal_vel)
    r2, r3 = r2.reshape(n, k, -1, 2, 9), r3.reshape(n, k, -1, 3, 9)
    np.testing.assert_array_equal(r3[..., :2, :], r2)
    np.testing.assert_array_equal(r3[..., 2, 3:6], 0.0)
    np.testing.assert_array_equal(r3[..., 2, :3], r2[..., 0, :3])
    goal_pos = env.world.state.pos + heading_rotation(direction, env.headings())
    goal_w = heading_rotation(goal_vel, env.headings())
    assert np.all(three.per_primitive(goal_pos, goal_w)[1] <= two.per_primitive(goal_pos, goal_w)[1] + 1e-6)
    env.close()


def test_search_options_are_checked():
    env = _env()
    env.reset(seed=0)
    for bad in ((), (np.nan,), ((1.0, 0.5),)):
        with pytest.raises(ValueError, match="velocity_scales"):
            PrimitiveMapper(env, velocity_scales=bad)
        with pytest.raises(ValueError, match="velocity_scales"):
            LocalPlannerController(velocity_scales=bad)
    ctrl = LocalPlannerController(velocity_scales=(1.0, 0.5, 0.0), centre_candidates=True)
    ctrl.reset(_info(env))
    assert ctrl.mapper.centre_candidates and list(ctrl.mapper.velocity_scales) == [1.0, 0.5, 0.0]
    env.close()
