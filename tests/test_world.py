"""World lifecycle, contacts, determinism, resets and bad input."""

import numpy as np
import pybullet as p
import pytest

from gym_uav_formation.sim import CylinderField, Reference, World


def fly(world, ref_fn, seconds):
    states = []
    for k in range(int(seconds * world.ctrl_hz)):
        states.append(world.step(ref_fn(k)))
    return states


def test_contact_with_the_cylinder_it_hits():
    field = CylinderField.from_rows([(20.0, 5.0, 0.5, 5.0), (8.0, 0.0, 0.4, 5.0), (20.0, -5.0, 0.5, 5.0)])
    with World(1, obstacles=field) as w:
        w.reset(positions=[[5.0, 0.0, 1.5]])
        target = np.array([[11.0, 0.0, 1.5]])  # straight through obstacle 1
        hits = []
        for _ in range(4 * w.ctrl_hz):
            w.step(target)
            hits += w.contacts
        obstacle_hits = {c.other for c in hits if c.kind == "obstacle"}
        assert obstacle_hits == {1}
        assert all(c.uav == 0 for c in hits)
        assert w.state.pos[0, 0] < 8.0  # the cylinder stopped it


def test_ground_and_uav_contacts():
    with World(2, obstacles="none") as w:
        w.reset(positions=[[0.0, 0.0, 1.0], [0.0, 0.5, 1.0]])
        kinds = set()
        for _ in range(3 * w.ctrl_hz):  # both fly to the same point, then down through the floor
            w.step([[0.0, 0.25, 1.0], [0.0, 0.25, 1.0]])
            kinds |= {(c.uav, c.kind, c.other) for c in w.contacts}
        assert (0, "uav", 1) in kinds and (1, "uav", 0) in kinds
        for _ in range(3 * w.ctrl_hz):
            w.step([[0.0, -1.0, -1.0], [0.0, 2.0, -1.0]])
        m = w.contact_matrix()
        assert m["ground"].all() and m["any"].all()
        assert all(c.other == -1 for c in w.contacts if c.kind == "ground")


def test_kinematic_contacts():
    field = CylinderField.from_rows([(10.0, 0.0, 0.5, 5.0)])
    with World(1, obstacles=field, dynamics="kinematic") as w:
        w.reset(positions=[[8.0, 0.0, 1.5]])
        w.step([[9.0, 0.0, 1.5]])
        assert w.contacts == []
        w.step([[9.5, 0.0, 1.5]])
        assert [(c.kind, c.other) for c in w.contacts] == [("obstacle", 0)]


def _episode(world, seed):
    world.reset(seed=seed)
    start = world.state.pos
    out = []
    for k in range(10 * world.ctrl_hz):
        t = k * world.ctrl_dt
        s = world.step(start + [0.8 * t, 0.5 * np.sin(t), 0.2 * np.sin(0.5 * t)])
        out.append(np.concatenate([s.pos, s.quat, s.vel, s.angvel], axis=1))
    return np.array(out)


def test_determinism_same_seed_bitwise_and_seed_zero():
    a, b = World(6, obstacles="medium"), World(6, obstacles="medium")
    try:
        ea, eb = _episode(a, 0), _episode(b, 0)
        np.testing.assert_array_equal(ea, eb)
        np.testing.assert_array_equal(a.obstacles.data, b.obstacles.data)
        # resetting the same world with the same seed replays the episode exactly
        np.testing.assert_array_equal(_episode(a, 0), ea)
        field0 = a.obstacles.data.copy()
        a.reset(seed=1)
        assert not np.array_equal(a.obstacles.data, field0)
        # seed None continues the stream: a new field each reset
        f1 = a.obstacles.data.copy()
        a.reset()
        assert not np.array_equal(a.obstacles.data, f1)
    finally:
        a.close()
        b.close()


def test_two_worlds_are_independent_and_close_is_idempotent():
    a = World(2, obstacles="low", seed=1)
    b = World(2, obstacles="high", seed=2)
    assert a.client_id != b.client_id
    assert len(a.obstacles) == 50 and len(b.obstacles) == 100
    b_before = b.state.pos.copy()
    start = a.state.pos
    for _ in range(48):
        a.step(start + [1.0, 0, 0])
    np.testing.assert_array_equal(b.state.pos, b_before)
    assert p.getNumBodies(physicsClientId=a.client_id) == 1 + 2 + 50
    a.close()
    a.close()
    assert a.closed
    with pytest.raises(RuntimeError, match="closed"):
        a.step(start)
    with pytest.raises(RuntimeError, match="closed"):
        a.reset()
    b.step(b_before)  # still alive
    b.close()


def test_reset_reuses_bodies():
    with World(6, obstacles="medium", seed=0) as w:
        uav_ids = list(w.uav_ids)
        fixed = CylinderField(w.obstacles.data)
        w.reset(obstacles=fixed)
        n_bodies = p.getNumBodies(physicsClientId=w.client_id)
        obstacle_ids = w.obstacle_ids
        for _ in range(5):
            w.reset()
        assert w.uav_ids == uav_ids
        assert p.getNumBodies(physicsClientId=w.client_id) == n_bodies  # nothing loaded again
        assert w.obstacle_ids == obstacle_ids
        # random fields on a size grid: after a warm-up almost every obstacle reuses a pooled body
        w.reset(obstacles="medium")
        for seed in range(30):
            w.reset(seed=seed)
        before = p.getNumBodies(physicsClientId=w.client_id)
        for seed in range(30, 60):
            w.reset(seed=seed)
        created = p.getNumBodies(physicsClientId=w.client_id) - before
        assert created < 0.05 * 30 * 75
        # the live obstacles sit where the field says; pooled spares are parked out of the way
        for i, b in enumerate(w.obstacle_ids):
            pos, _ = p.getBasePositionAndOrientation(b, physicsClientId=w.client_id)
            x, y, r, h = w.obstacles.data[i]
            np.testing.assert_allclose(pos, [x, y, h / 2])


def test_bad_input_raises_clear_errors():
    with pytest.raises(ValueError, match="num_uavs"):
        World(0)
    with pytest.raises(ValueError, match="multiple of ctrl_hz"):
        World(1, physics_hz=240, ctrl_hz=50)
    with pytest.raises(ValueError, match="ctrl_hz"):
        World(1, ctrl_hz=0)
    with pytest.raises(ValueError, match="dynamics"):
        World(1, dynamics="magic")
    with World(2, obstacles="none") as w:
        s0 = w.state
        with pytest.raises(ValueError, match=r"shape \(2, 3\)"):
            w.step(np.zeros((3, 3)))
        with pytest.raises(ValueError, match="NaN"):
            w.step(np.full((2, 3), np.nan))
        with pytest.raises(ValueError, match="vel"):
            w.step(np.zeros((2, 3)), vel=np.zeros(3))
        with pytest.raises(ValueError, match="inf"):
            w.step(np.zeros((2, 3)), acc=np.full((2, 3), np.inf))
        with pytest.raises(ValueError, match="yaw"):
            w.step(np.zeros((2, 3)), yaw=np.zeros((2, 1)))
        with pytest.raises(ValueError, match="the world has 2"):
            w.step(Reference.make(3, np.zeros((3, 3))))
        with pytest.raises(ValueError, match="positions|pos"):
            w.reset(positions=np.zeros((5, 3)))
        # nothing reached the physics: state and clock unchanged
        np.testing.assert_array_equal(w.state.pos, s0.pos)
        assert w.time == 0.0 and w.physics_steps == 0


def test_gui_without_display_raises(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    with pytest.raises(RuntimeError, match="display"):
        World(1, gui=True)


def test_clock_and_rates():
    with World(1, obstacles="none", physics_hz=480, ctrl_hz=96) as w:
        assert w.substeps == 5
        s = w.state.pos
        for _ in range(96):
            w.step(s)
        assert w.time == pytest.approx(1.0) and w.physics_steps == 480


def test_disarmed_uav_falls_and_others_fly_on():
    with World(2, obstacles="none") as w:
        start = np.array([[0.0, 0.0, 1.5], [0.0, 2.0, 1.5]])
        w.reset(positions=start)
        w.disarm([1])
        for _ in range(2 * w.ctrl_hz):
            s = w.step(start)
        assert np.linalg.norm(s.pos[0] - start[0]) < 0.02
        assert s.pos[1, 2] < 0.1 and w.contact_matrix()["ground"][1]
        w.reset(positions=start)
        assert w.armed.all()
    with World(2, obstacles="none", dynamics="kinematic") as w:
        w.reset(positions=start)
        w.disarm(np.array([False, True]))
        s = w.step(start + 1.0)
        np.testing.assert_array_equal(s.pos, [start[0] + 1.0, start[1]])


def test_static_bodies_generate_no_contacts():
    """Obstacles stand on the ground and spares are parked below it: neither may create contact pairs."""
    with World(2, obstacles="high", seed=0) as w:
        for seed in range(3):
            w.reset(seed=seed)
        s = w.state.pos
        for _ in range(5):
            w.step(s)
        assert p.getContactPoints(physicsClientId=w.client_id) == ()


@pytest.mark.parametrize("dynamics", ["pybullet", "kinematic"])
def test_fly_equals_repeated_steps(dynamics):
    field = CylinderField.from_rows([(7.0, 0.0, 0.4, 5.0)])
    k = np.arange(1, 97)[:, None, None] / 48.0
    start = np.array([[5.0, 0.0, 1.5], [5.0, 2.0, 1.5]])
    pos = start + k * [1.5, 0.0, 0.0]  # UAV 0 flies into the cylinder
    vel = np.broadcast_to([1.5, 0.0, 0.0], pos.shape)
    yaw = np.zeros(pos.shape[:2])
    with World(2, obstacles=field, dynamics=dynamics) as a, World(2, obstacles=field, dynamics=dynamics) as b:
        a.reset(positions=start)
        b.reset(positions=start)
        log = a.fly(pos, vel, None, yaw)
        hits = []
        for t in range(len(pos)):
            s = b.step(pos[t], vel[t])
            np.testing.assert_array_equal(log.pos[t], s.pos)
            hits.append(b.contact_matrix()["obstacle"])
        np.testing.assert_array_equal(log.obstacle, np.array(hits))
        assert log.obstacle[:, 0].any() and not log.obstacle[:, 1].any()
        assert log.times[-1] == pytest.approx(2.0) and a.time == b.time
        with pytest.raises(ValueError, match="shape"):
            a.fly(pos[:, :1])
        with pytest.raises(ValueError, match="NaN"):
            a.fly(pos, vel=np.full(pos.shape, np.nan))
