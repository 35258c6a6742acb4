"""Tests of the episode metrics against hand-computed values and invariants."""

import importlib
import math

import numpy as np
import pytest

from gym_uav_formation.metrics import EpisodeRecord, aggregate, compute_metrics, contacts_from_geometry, format_mean_std
from gym_uav_formation.sim.obstacles import CylinderField


def _ref_laplacian(p):
    a = np.array([[np.sum((pi - pj) ** 2) for pj in p] for pi in p])
    d = a.sum(1)
    return np.eye(len(p)) - a / np.sqrt(np.outer(d, d))


def ref_percent(positions, desired):
    """Independent 100 * ||L - L_des||_F^2 / ||L_des||_F^2, leading dims by loop."""
    pos = np.asarray(positions, float)
    ld = _ref_laplacian(np.asarray(desired, float))
    flat = pos.reshape(-1, *pos.shape[-2:])
    vals = [100 * np.sum((_ref_laplacian(p) - ld) ** 2) / np.sum(ld**2) for p in flat]
    return np.array(vals).reshape(pos.shape[:-2])


def _real_percent():
    for mod in ("gym_uav_formation.formation", "gym_uav_formation.formation.laplacian"):
        try:
            return getattr(importlib.import_module(mod), "formation_error_percent")
        except (ImportError, AttributeError):
            continue
    return None


REAL_PCT = _real_percent()
PCT = REAL_PCT or ref_percent


def _tiny():
    t = np.array([0.0, 1.0, 2.0])
    p0 = np.array([[0, 0, 1], [1, 0, 1], [2, 0, 1]], float)
    p1 = p0 + [0, 2, 0]
    pos = np.stack([p0, p1], axis=1)  # (3, 2, 3)
    centroid = pos.mean(1)
    target = centroid + np.array([[0, 0, 0], [0.3, 0.4, 0], [0, 0, 1.0]])
    contacts = np.array([[False, False], [True, False], [False, False]])
    field = CylinderField.from_rows([(1.0, -1.0, 0.5, 5.0)])
    return EpisodeRecord(t, pos, target, contacts, field)


def test_hand_computed_tiny_episode():
    m = compute_metrics(_tiny(), formation_error_percent_fn=PCT)
    assert m["tracking_error_m"] == pytest.approx(0.5)  # (0 + 0.5 + 1) / 3
    assert m["max_tracking_error_m"] == pytest.approx(1.0)
    assert m["collision_rate_pct"] == pytest.approx(100 / 6)  # 1 of 6 UAV-steps
    assert m["any_collision"] == 1.0
    d0 = [math.sqrt(2) - 0.5, 0.5, math.sqrt(2) - 0.5]
    d1 = [math.sqrt(10) - 0.5, 2.5, math.sqrt(10) - 0.5]
    assert m["min_obstacle_distance_m"] == pytest.approx(0.5)
    assert m["mean_obstacle_distance_m"] == pytest.approx(np.mean(d0 + d1))
    assert m["min_uav_distance_m"] == pytest.approx(2.0)
    assert m["mean_uav_distance_m"] == pytest.approx(2.0)
    assert math.isnan(m["formation_error_pct"])  # no template
    assert m["path_length_m"] == pytest.approx(2.0)
    np.testing.assert_allclose(m["path_length_per_uav_m"], [2.0, 2.0])
    assert m["mean_speed_mps"] == pytest.approx(1.0)
    assert m["duration_s"] == 2.0 and m["num_steps"] == 3 and m["num_uavs"] == 2


def test_formation_error_percent_mean_over_steps():
    tri = np.array([[1, 0, 0], [-0.5, math.sqrt(3) / 2, 0], [-0.5, -math.sqrt(3) / 2, 0]])
    squashed = tri * [1, 0.5, 1]
    pos = np.stack([tri * 2 + [5, 0, 1.5], squashed + [6, 0, 1.5], tri + [7, 0, 1.5]])
    rec = EpisodeRecord([0, 0.1, 0.2], pos, pos.mean(1), np.zeros((3, 3), bool), None, tri)
    m = compute_metrics(rec, formation_error_percent_fn=PCT)
    # L(tri) = I - (J - I)/2; by hand, the squashed triangle has squared sides 1.5^2 + 0.75/4 = 2.4375 (twice) and 0.75
    a = np.array([[0, 2.4375, 2.4375], [2.4375, 0, 0.75], [2.4375, 0.75, 0]])
    d = a.sum(1)
    lsq = np.eye(3) - a / np.sqrt(np.outer(d, d))
    ldes = np.eye(3) - (np.ones((3, 3)) - np.eye(3)) / 2
    expected = 100 * np.sum((lsq - ldes) ** 2) / np.sum(ldes**2) / 3
    assert m["formation_error_pct"] == pytest.approx(expected, rel=1e-10)
    assert m["formation_error_pct"] > 0
    # per-step templates: the squashed step matched by its own template -> 0 at every step
    rec2 = EpisodeRecord([0, 0.1, 0.2], pos, pos.mean(1), None, None, np.stack([tri, squashed, tri]))
    m2 = compute_metrics(rec2, formation_error_percent_fn=PCT)
    assert m2["formation_error_pct"] == pytest.approx(0.0, abs=1e-10)
    assert math.isnan(m2["collision_rate_pct"])
    # no obstacles: distances are +inf
    assert m2["min_obstacle_distance_m"] == math.inf


def _random_record(seed, t_steps=40, n=4, template=True):
    rng = np.random.default_rng(seed)
    t = np.arange(t_steps) * 0.1
    walk = np.cumsum(rng.normal(0, 0.1, (t_steps, n, 3)), axis=0)
    tpl = np.array([[np.cos(a), np.sin(a), 0] for a in np.linspace(0, 2 * np.pi, n, endpoint=False)])
    pos = walk + tpl[None] * 1.5 + [5, 0, 1.5]
    target = pos.mean(1) + rng.normal(0, 0.2, (t_steps, 3))
    contacts = rng.random((t_steps, n)) < 0.1
    field = CylinderField.from_rows([(8.0, 1.0, 0.6, 4.0), (2.0, -2.0, 0.4, 5.0), (5.0, 4.0, 0.5, 1.0)])
    vel = np.gradient(pos, t, axis=0)
    return EpisodeRecord(t, pos, target, contacts, field, tpl if template else None, vel)


def test_invariants():
    rec = _random_record(0)
    m = compute_metrics(rec, formation_error_percent_fn=PCT)
    assert 0 <= m["collision_rate_pct"] <= 100
    assert m["min_obstacle_distance_m"] <= m["mean_obstacle_distance_m"]
    assert m["min_uav_distance_m"] <= m["mean_uav_distance_m"]
    assert m["tracking_error_m"] <= m["max_tracking_error_m"]
    assert m["formation_error_pct"] >= 0
    # translating everything horizontally (swarm, target, obstacles) changes nothing
    off = np.array([3.0, -7.0, 0.0])
    moved = EpisodeRecord(rec.times, rec.positions + off, rec.target_positions + off, rec.contacts,
                          CylinderField(rec.field.data + np.r_[off[:2], 0, 0]), rec.template, rec.velocities)
    mm = compute_metrics(moved, formation_error_percent_fn=PCT)
    for k, v in m.items():
        np.testing.assert_allclose(mm[k], v, rtol=1e-9, atol=1e-9, err_msg=k)
    # relabelling the UAVs (with their template slots) permutes only the per-UAV array
    perm = np.array([2, 0, 3, 1])
    pr = EpisodeRecord(rec.times, rec.positions[:, perm], rec.target_positions, rec.contacts[:, perm], rec.field,
                       rec.template[perm], rec.velocities[:, perm])
    mp = compute_metrics(pr, formation_error_percent_fn=PCT)
    for k, v in m.items():
        np.testing.assert_allclose(mp[k], v[perm] if k == "path_length_per_uav_m" else v, rtol=1e-9, err_msg=k)
    # path length is unchanged by reversing time, and at least the net displacement
    rev = EpisodeRecord(rec.times, rec.positions[::-1], rec.target_positions[::-1], rec.contacts, rec.field)
    np.testing.assert_allclose(compute_metrics(rev)["path_length_per_uav_m"], m["path_length_per_uav_m"])
    net = np.linalg.norm(rec.positions[-1] - rec.positions[0], axis=1)
    assert np.all(m["path_length_per_uav_m"] >= net - 1e-12)
    # obstacle distance ignores the ground: flying lower does not change it below the tops
    low = EpisodeRecord(rec.times, rec.positions * [1, 1, 0.5], rec.target_positions, rec.contacts, rec.field)
    assert compute_metrics(low)["min_obstacle_distance_m"] > 0


def test_velocities_and_single_uav():
    t = np.array([0.0, 0.5, 1.0])
    pos = np.array([[[0, 0, 1]], [[1, 0, 1]], [[1, 1, 1]]], float)
    vel = np.array([[[2, 0, 0]], [[0, 2, 0]], [[0, 0, 0]]], float)
    m = compute_metrics(EpisodeRecord(t, pos, pos[:, 0], np.zeros((3, 1), bool), None, None, vel))
    assert m["mean_speed_mps"] == pytest.approx(4 / 3)
    assert m["min_uav_distance_m"] == math.inf and m["tracking_error_m"] == 0.0
    assert m["collision_rate_pct"] == 0.0 and m["any_collision"] == 0.0
    m1 = compute_metrics(EpisodeRecord(t[:1], pos[:1], pos[0, 0], None, None))
    assert m1["path_length_m"] == 0.0 and math.isnan(m1["mean_speed_mps"])


def test_record_validation():
    t = [0.0, 1.0]
    pos = np.zeros((2, 3, 3))
    with pytest.raises(ValueError):
        EpisodeRecord([0.0, 0.0], pos, np.zeros(3))
    with pytest.raises(ValueError):
        EpisodeRecord(t, pos[0], np.zeros(3))
    with pytest.raises(ValueError):
        EpisodeRecord(t, pos, np.zeros(3), contacts=np.zeros((2, 2), bool))
    with pytest.raises(ValueError):
        EpisodeRecord(t, pos, np.zeros(3), template=np.zeros((2, 3)))
    rec = EpisodeRecord(t, pos, [1.0, 2.0, 3.0])  # a fixed target broadcasts
    assert rec.target_positions.shape == (2, 3) and rec.num_steps == 2 and rec.num_uavs == 3


def test_contacts_from_geometry():
    field = CylinderField.from_rows([(0.0, 0.0, 1.0, 3.0)])
    pos = np.array([[[1.05, 0, 1], [5, 0, 1], [5.1, 0, 1]], [[2, 0, 1], [5, 0, 1], [7, 0, 1]]])
    hit = contacts_from_geometry(pos, field, radius=0.1)
    np.testing.assert_array_equal(hit, [[True, True, True], [False, False, False]])
    hit_g = contacts_from_geometry(pos * [1, 1, 0.05], field, radius=0.1, ground=True)
    assert hit_g.all()


def test_aggregate_mean_std():
    ms = [compute_metrics(_random_record(s), formation_error_percent_fn=PCT) for s in range(4)]
    agg = aggregate(ms)
    vals = np.array([m["tracking_error_m"] for m in ms])
    assert agg["tracking_error_m"]["mean"] == pytest.approx(vals.mean())
    assert agg["tracking_error_m"]["std"] == pytest.approx(vals.std())
    assert agg["tracking_error_m"]["n"] == 4
    assert aggregate(ms, ddof=1)["tracking_error_m"]["std"] == pytest.approx(vals.std(ddof=1))
    assert agg["path_length_per_uav_m"]["mean"].shape == (4,)
    # hand-computed
    simple = aggregate([{"a": 1.0, "b": "x"}, {"a": 3.0, "b": "y"}])
    assert simple == {"a": {"mean": 2.0, "std": 1.0, "n": 2}}
    # per-UAV arrays of different N are skipped; scalars still aggregate
    mixed = aggregate([ms[0], compute_metrics(_random_record(9, n=3), formation_error_percent_fn=PCT)])
    assert "path_length_per_uav_m" not in mixed and "collision_rate_pct" in mixed
    assert aggregate([]) == {}
    assert math.isnan(aggregate([{"a": 1.0}], ddof=1)["a"]["std"])
    txt = format_mean_std(simple, digits=2)
    assert txt == {"a": "2.00 ± 1.00"}


@pytest.mark.skipif(REAL_PCT is None, reason="formation.formation_error_percent not available yet")
def test_default_formation_module_matches_reference():
    rec = _random_record(5)
    np.testing.assert_allclose(REAL_PCT(rec.positions, rec.template), ref_percent(rec.positions, rec.template), rtol=1e-10)
    try:
        m = compute_metrics(rec)
    except ImportError:
        pytest.skip("gym_uav_formation.formation does not export formation_error_percent yet")
    assert m["formation_error_pct"] == pytest.approx(compute_metrics(rec, formation_error_percent_fn=ref_percent)["formation_error_pct"])


def test_path_ratio_sees_circling_and_skips_crashed_uavs():
    """Target on a straight line; one UAV keeps pace, one circles its slot, one crashed (alive=False)."""
    t = np.linspace(0.0, 10.0, 2001)
    target = np.stack([t, np.zeros_like(t), np.full_like(t, 1.5)], axis=1)  # 1 m/s, 10 m
    radius, omega = 0.5, 2 * np.pi / 2.0  # one loop of 0.5 m every 2 s on top of the target's motion
    pace = target + [0.0, 2.0, 0.0]
    circle = target + np.stack([radius * np.cos(omega * t), -2 + radius * np.sin(omega * t), 0 * t], axis=1)
    crashed = np.repeat(target[:1] + [0.0, 4.0, 0.0], len(t), axis=0)  # fell at once, never moved
    pos = np.stack([pace, circle, crashed], axis=1)
    # circle's exact length: integral of |(1 - r w sin, r w cos)| over 10 s, by a fine independent sum
    vx, vy = 1 - radius * omega * np.sin(omega * t), radius * omega * np.cos(omega * t)
    circle_len = np.trapezoid(np.hypot(vx, vy), t)
    m = compute_metrics(EpisodeRecord(t, pos, target, alive=[True, True, False]))
    assert m["target_path_length_m"] == pytest.approx(10.0, rel=1e-9)
    assert m["path_ratio"] == pytest.approx((10.0 + circle_len) / 2 / 10.0, rel=1e-4)
    assert m["path_ratio"] > 1.3  # circling shows up in the number (the circler alone flies 1.73x)
    alone = compute_metrics(EpisodeRecord(t, pos[:, :1], target))
    assert alone["path_ratio"] == pytest.approx(1.0, rel=1e-9)
    still = compute_metrics(EpisodeRecord(t, pos, target[:1].repeat(len(t), 0), alive=[True, True, False]))
    assert math.isnan(still["path_ratio"])  # the target did not move
    with pytest.raises(ValueError, match="alive"):
        EpisodeRecord(t, pos, target, alive=[True, False])
