"""Closed-loop flight in full PyBullet physics: hover, steps and trajectory tracking."""

import numpy as np
import pytest

from gym_uav_formation.sim import World

START = np.array([[0.0, 0.0, 1.5], [0.0, 3.0, 1.5], [0.0, 6.0, 1.5]])


@pytest.fixture(scope="module")
def world():
    w = World(3, obstacles="none", seed=0)
    yield w
    w.close()


@pytest.mark.parametrize("drag", [False, True])
def test_hover_holds_position(drag):
    with World(3, obstacles="none", drag=drag) as w:
        yaw = np.array([0.0, 1.0, -2.5])
        w.reset(positions=START, yaw=yaw)
        worst = 0.0
        for _ in range(10 * w.ctrl_hz):
            s = w.step(START, yaw=yaw)
            worst = max(worst, np.linalg.norm(s.pos - START, axis=1).max())
        assert worst < 0.02
        assert np.all(s.rpm > 0.9 * w.params.hover_rpm) and np.all(s.rpm < 1.1 * w.params.hover_rpm)


def test_hover_recovers_from_offset(world):
    world.reset(positions=START + [[0.05, -0.05, 0.05]] * 3)
    for _ in range(2 * world.ctrl_hz):
        world.step(START)
    worst = 0.0
    for _ in range(8 * world.ctrl_hz):
        worst = max(worst, np.linalg.norm(world.step(START).pos - START, axis=1).max())
    assert worst < 0.02


def test_step_response_each_axis(world):
    """1 m steps in x (UAV 0), y (UAV 1), z (UAV 2): settle within 2 s, overshoot <= 20%."""
    world.reset(positions=START)
    goal = START + np.eye(3)
    traj = np.array([world.step(goal).pos for _ in range(4 * world.ctrl_hz)])
    t = np.arange(1, len(traj) + 1) * world.ctrl_dt
    for axis in range(3):
        x = traj[:, axis, axis] - START[axis, axis]
        assert (x.max() - 1.0) <= 0.20, f"axis {axis} overshoot {x.max() - 1:.2f}"
        outside = np.flatnonzero(np.abs(x - 1.0) > 0.05)  # 5% band
        settle = t[outside[-1] + 1] if len(outside) else 0.0
        assert settle <= 2.0, f"axis {axis} settles at {settle:.2f} s"
        # the other axes stay put
        others = [a for a in range(3) if a != axis]
        assert np.abs(traj[:, axis, others] - START[axis, others]).max() < 0.1


def test_tracks_smooth_3d_reference(world):
    """A circle at 1 m/s with a vertical sinusoid, acceleration feed-forward: RMS < 5 cm."""
    radius, omega = 2.0, 0.5
    world.reset(positions=START + [radius, 0, 0])
    errs = []
    for k in range(1, 20 * world.ctrl_hz + 1):
        t = k * world.ctrl_dt
        ph = omega * t
        pos = START + [radius * np.cos(ph), radius * np.sin(ph), 0.3 * np.sin(0.5 * t)]
        vel = np.tile([-radius * omega * np.sin(ph), radius * omega * np.cos(ph), 0.15 * np.cos(0.5 * t)], (3, 1))
        acc = np.tile([-radius * omega**2 * np.cos(ph), -radius * omega**2 * np.sin(ph), -0.075 * np.sin(0.5 * t)], (3, 1))
        s = world.step(pos, vel, acc, yaw=np.full(3, ph))
        errs.append(np.linalg.norm(s.pos - pos, axis=1))
    errs = np.array(errs)[world.ctrl_hz:]  # starts at rest on a 1 m/s reference: score from 1 s on
    rms = np.sqrt(np.mean(errs**2))
    assert rms < 0.05, rms
    np.testing.assert_allclose(np.linalg.norm(s.vel, axis=1), np.linalg.norm(vel, axis=1), atol=0.1)


def test_rotor_limits_respected(world):
    world.reset(positions=START)
    far = START + [[30.0, 0, 10.0]] * 3  # a huge step saturates the motors
    for _ in range(world.ctrl_hz):
        s = world.step(far)
        assert np.all(s.rpm >= 0) and np.all(s.rpm <= world.params.max_rpm + 1e-6)
    # the tilt limit keeps it flying upright
    assert np.all(s.rotation[:, 2, 2] > np.cos(np.deg2rad(60)))


def test_kinematic_mode_follows_reference_exactly():
    with World(2, obstacles="none", dynamics="kinematic") as w:
        w.reset(positions=START[:2])
        for k in range(1, 49):
            pos = START[:2] + [0.02 * k, 0.0, 0.01 * k]
            acc = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
            s = w.step(pos, np.full((2, 3), 0.5), acc, yaw=np.array([0.3, 0.0]))
            np.testing.assert_array_equal(s.pos, pos)
            np.testing.assert_array_equal(s.vel, np.full((2, 3), 0.5))
        # attitude from differential flatness: body z along a + g, heading = yaw
        R = s.rotation
        z_expected = np.array([1.0, 0.0, 9.81]) / np.hypot(1.0, 9.81)
        np.testing.assert_allclose(R[0, :, 2], z_expected, atol=1e-12)
        np.testing.assert_allclose(R[1], np.eye(3), atol=1e-12)
        assert w.time == pytest.approx(1.0)
