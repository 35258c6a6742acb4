"""Classical baselines: the primitive mapper, and each baseline against a random controller."""

from __future__ import annotations

import numpy as np
import pytest

from gym_uav_formation.baselines import (
    FlyAtTargetController,
    IAPFController,
    LeaderFollowerController,
    PrimitiveMapper,
    RandomController,
    SlotPlannerController,
    VRBController,
)
from gym_uav_formation.baselines.fields import neighbour_repulsion, obstacle_repulsion
from gym_uav_formation.envs import FormationTrackingEnv
from gym_uav_formation.planning import PrimitiveLibrary, RefinementBounds, plan_primitives


def _env(**kw) -> FormationTrackingEnv:
    base = dict(dynamics="kinematic", sensing=None, max_steps=40)
    base.update(kw)
    return FormationTrackingEnv("paper-low", **base)


def _episode(controller, seed: int, **kw) -> dict:
    env = _env(**kw)
    obs, _ = env.reset(seed=seed)
    controller.reset({"env": env, "num_uavs": env.num_uavs, "agents": list(env.agents), "seed": seed})
    while env.agents:
        obs, *_ = env.step(controller.act({a: obs[a] for a in env.agents}))
    m = env.episode_metrics()
    m["survivors"], m["steps"] = int(env.alive.sum()), env.steps
    env.close()
    return m


def test_mapper_reaches_a_reachable_goal():
    """A goal made by a known primitive-plus-refinement is mapped to an action that lands as close."""
    env = _env()
    obs, _ = env.reset(seed=3)
    expert = IAPFController()
    expert.reset({"env": env})
    for _ in range(6):  # a swarm under way, as the mapper meets it in an episode
        obs, *_ = env.step(expert.act(obs))
    rng = np.random.default_rng(0)
    s = env.world.state
    index = rng.integers(0, 15, env.num_uavs)
    refine = rng.uniform(-1, 1, (env.num_uavs, 9)) * [1, 1, 1, 0.5, 0.5, 0.5, 0, 0, 0]
    traj = plan_primitives(s.pos, s.vel, env.last_acceleration, index, refine, env.headings(), env.world.params,
                           library=env.library)
    goal_p = traj.evaluate(env.decision_period, order=0)
    goal_v = traj.evaluate(env.decision_period, order=1)
    mapper = PrimitiveMapper(env, distance_levels=np.linspace(-1, 1, 9), velocity_scales=(1.0, 0.0), velocity_weight=0.0)
    idx, ref = mapper(goal_p, goal_v)
    assert idx.shape == (env.num_uavs,) and ref.shape == (env.num_uavs, 9)
    assert np.all(np.abs(ref) <= 1.0)
    got = plan_primitives(s.pos, s.vel, env.last_acceleration, idx, ref, env.headings(), env.world.params,
                          library=env.library).evaluate(env.decision_period, order=0)
    miss = np.linalg.norm(got - goal_p, axis=1)
    # no worse than the best unrefined primitive (an independent brute force over the 15)
    n = env.num_uavs
    plain = plan_primitives(np.repeat(s.pos, 15, 0), np.repeat(s.vel, 15, 0), np.repeat(env.last_acceleration, 15, 0),
                            np.tile(np.arange(15), n), np.zeros((15 * n, 9)), np.repeat(env.headings(), 15),
                            env.world.params, library=env.library).evaluate(env.decision_period, order=0)
    best_plain = np.linalg.norm(plain.reshape(n, 15, 3) - goal_p[:, None], axis=-1).min(axis=1)
    assert np.all(miss <= best_plain + 1e-9), (miss, best_plain)
    # and close on the whole: the search aims at the goal direction with d' >= 0.5 m, so a goal that a
    # sharp, short hop off the goal line produced (here 0.25 m sideways while flying 1.4 m/s) can stay missed
    step = np.linalg.norm(goal_p - s.pos, axis=1)
    assert np.mean(miss) <= 0.2 * np.mean(step), (miss, step)


def test_mapper_rejects_bad_goals():
    env = _env()
    env.reset(seed=0)
    mapper = PrimitiveMapper(env)
    with pytest.raises(ValueError, match="shape"):
        mapper(np.zeros((2, 3)), np.zeros((2, 3)))
    bad = np.zeros((env.num_uavs, 3))
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        mapper(bad, np.zeros_like(bad))


def test_clearance_check_avoids_a_cylinder_in_the_way():
    """With the clearance check, the mapped step of a UAV aimed through a cylinder keeps out of it."""
    env = FormationTrackingEnv("paper-low", num_uavs=1, dynamics="kinematic", sensing=None,
                               obstacles=[[7.0, 0.0, 0.6, 5.0]], formation="circle")
    env.reset(seed=0)
    pos = env.world.state.pos
    assert abs(pos[0, 1]) < 0.3 and 6.4 - pos[0, 0] > 0.8  # the cylinder is straight ahead, 1-1.5 m away
    goal = pos + np.array([[3.0, 0.0, 0.0]])  # straight through the cylinder
    naive = PrimitiveMapper(env, obstacle_margin=None)
    safe = PrimitiveMapper(env, obstacle_margin=0.5, check_horizon=2.0)
    for mapper, expect_clear in ((naive, False), (safe, True)):
        idx, ref = mapper(goal, np.array([[2.0, 0.0, 0.0]]))
        traj = plan_primitives(pos, env.world.state.vel, env.last_acceleration, idx, ref, env.headings(),
                               env.world.params, **env.planner_kwargs)
        pts = traj.evaluate(np.linspace(0.1, 2.0, 20), order=0)[:, 0]
        clearance = np.linalg.norm(pts[:, :2] - [7.0, 0.0], axis=1).min() - 0.6
        assert (clearance > 0.2) == expect_clear, clearance
    env.close()


def test_repulsion_fields_point_away():
    pos = np.array([[0.0, 0.0, 1.0], [0.5, 0.0, 1.0]])
    field = np.array([[0.0, 1.5, 0.5, 5.0]])  # cylinder to the +y side of UAV 0, gap 1.0
    push = obstacle_repulsion(pos[:1], field, influence=2.0, gain=1.0)
    assert push[0, 1] < 0 and abs(push[0, 0]) < 1e-12  # away from the cylinder
    far = obstacle_repulsion(pos[:1], field, influence=0.5, gain=1.0)
    assert np.allclose(far, 0.0)  # outside the influence distance
    above = obstacle_repulsion(np.array([[0.0, 0.0, 6.0]]), field, influence=2.0, gain=1.0)
    assert np.allclose(above, 0.0)  # flying over the top
    nb = neighbour_repulsion(pos, np.array([True, True]), safe_distance=1.0, gain=1.0)
    assert nb[0, 0] < 0 < nb[1, 0] and np.allclose(nb[0], -nb[1])  # equal and opposite


def test_baselines_need_the_env():
    for cls in (IAPFController, VRBController, LeaderFollowerController, SlotPlannerController):
        with pytest.raises(ValueError, match="env_info"):
            cls().reset({})
        with pytest.raises(RuntimeError, match="reset"):
            cls().act({})


@pytest.fixture(scope="module")
def random_metrics() -> list[dict]:
    return [_episode(RandomController(seed=s), seed=s) for s in (0, 1)]


@pytest.mark.parametrize("cls", [IAPFController, VRBController, LeaderFollowerController, SlotPlannerController])
def test_baseline_keeps_formation_better_than_random(cls, random_metrics):
    """Each baseline completes paper-low episodes and keeps the formation far better than random actions."""
    ours = [_episode(cls(), seed=s) for s in (0, 1)]
    for m in ours:
        assert m["steps"] == 40 and m["survivors"] == 6  # every UAV flew the whole episode
    f_ours = np.mean([m["formation_error_pct"] for m in ours])
    f_rand = np.mean([m["formation_error_pct"] for m in random_metrics])
    t_ours = np.mean([m["tracking_error_m"] for m in ours])
    t_rand = np.mean([m["tracking_error_m"] for m in random_metrics])
    assert f_ours < 0.6 * f_rand, (f_ours, f_rand)
    assert t_ours < 0.5 * t_rand, (t_ours, t_rand)


def test_obstacle_aware_baselines_collide_less_than_fly_at_target():
    """IAPF and VRB keep clear of cylinders on paper-high; flying straight at the target does not."""
    kw = dict(obstacle_density="high", max_steps=60)
    naive = np.mean([_episode(FlyAtTargetController(), seed=s, **kw)["collision_rate_pct"] for s in (0, 1)])
    for cls in (IAPFController, VRBController, SlotPlannerController):
        rate = np.mean([_episode(cls(), seed=s, **kw)["collision_rate_pct"] for s in (0, 1)])
        assert rate < 0.5 * naive + 1e-9, (cls.__name__, rate, naive)


@pytest.mark.parametrize("timing", ["mean-speed", "nominal"])
def test_slot_following_keeps_pace_only_under_the_mean_speed_rule(timing):
    """Empty world, 1 m/s target: IAPF flies about the target's path under the mean-speed rule; under the
    old rule (every segment at half the speed limit, d' >= 2.5 m) it circles its slot and flies about twice as far."""
    old = RefinementBounds.from_params(library=PrimitiveLibrary(), delta_d_frac=0.5, speed_frac=0.5)
    env = FormationTrackingEnv("paper-medium", num_obstacles=0, dynamics="kinematic", sensing=None, max_steps=40,
                               segment_timing=timing, refinement_bounds=old if timing == "nominal" else None)
    obs, _ = env.reset(seed=100)
    ctrl = IAPFController()
    ctrl.reset({"env": env})
    snap = []
    while env.agents:
        obs, _, _, _, infos = env.step(ctrl.act(obs))
        snap.append(np.mean([i["reward_terms"]["r_s"] for i in infos.values()]))
    m = env.episode_metrics()
    env.close()
    if timing == "mean-speed":
        assert m["path_ratio"] <= 1.3 and m["tracking_error_m"] <= 0.3 and m["formation_error_pct"] <= 1.0, m
        # the first, rest-to-rest decision is not an outlier of the (scaled) snap term
        assert abs(snap[0]) <= 10 * abs(np.median(snap[1:])), snap[:5]
    else:
        assert m["path_ratio"] > 1.6, m


def test_fly_at_target_leads_the_target():
    """Fly-at-target reads only its own observation; it keeps pace and its centroid stays near the target."""
    env = FormationTrackingEnv("paper-medium", num_obstacles=0, dynamics="kinematic", sensing=None, max_steps=40)
    obs, _ = env.reset(seed=101)
    ctrl = FlyAtTargetController(library=env.library)
    while env.agents:
        obs, *_ = env.step(ctrl.act(obs))
    m = env.episode_metrics()
    env.close()
    assert m["path_ratio"] <= 1.3 and m["tracking_error_m"] <= 1.0, m


def test_slot_planner_is_iapf_without_the_obstacle_field(monkeypatch):
    """A cylinder beside a UAV bends IAPF's goal, not the slot planner's; and the planner tracks closer on paper-high."""
    from gym_uav_formation.sim.obstacles import CylinderField

    env = _env(obstacle_density="high", max_steps=60)
    env.reset(seed=0)
    info = {"env": env, "num_uavs": env.num_uavs, "agents": list(env.agents), "seed": 0}
    planner, iapf = SlotPlannerController(), IAPFController()
    goals = {}
    for name, field in (("empty", CylinderField()), ("beside", CylinderField(np.array([[*(env.world.state.pos[0, :2] + [0.0, 0.8]), 0.2, 5.0]])))):
        monkeypatch.setattr(env.world, "obstacles", field)
        for c in (planner, iapf):
            c.reset(info)
        goals[name] = (planner.command()[1], iapf.command()[1])
    np.testing.assert_array_equal(goals["empty"][0], goals["beside"][0])
    with pytest.raises(TypeError, match="repulsion"):
        SlotPlannerController(repulsion=1.0)
    assert np.linalg.norm(goals["empty"][1][0] - goals["beside"][1][0]) > 0.1  # IAPF is pushed off the cylinder
    env.close()
    kw = dict(obstacle_density="high", max_steps=60)
    ours = [_episode(SlotPlannerController(), seed=s, **kw) for s in (0, 1)]
    theirs = [_episode(IAPFController(), seed=s, **kw) for s in (0, 1)]
    assert all(m["survivors"] == 6 for m in ours)
    assert np.mean([m["tracking_error_m"] for m in ours]) < np.mean([m["tracking_error_m"] for m in theirs])
