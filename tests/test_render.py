"""Rendering: frame format, overlay geometry against TinyRenderer's own pixels, motion, determinism."""

import numpy as np
import pytest

from gym_uav_formation.render import (CameraPose, ChaseCamera, OverviewCamera, Renderer, project_points,
                                      uav_colours)
from gym_uav_formation.render.camera import SceneState, project_segments
from gym_uav_formation.sim import World

W, H = 320, 240
CYL = [8.0, 0.0, 0.8, 5.0]  # x, y, radius, height: straight ahead of the default chase heading (+x)


@pytest.fixture(scope="module")
def world():
    w = World(2, obstacles=np.array([CYL]), dynamics="kinematic", seed=0)
    yield w
    w.close()


def _start(world):
    world.reset(positions=[[0.0, -0.4, 1.5], [0.0, 0.4, 1.5]])


def red_mask(frame):
    f = frame.astype(int)
    return (f[..., 0] > 220) & (f[..., 1] < 40) & (f[..., 2] < 40)


def grey_mask(frame):
    f = frame.astype(int)
    spread = f.max(axis=-1) - f.min(axis=-1)
    return (spread < 12) & (f[..., 0] > 40) & (f[..., 0] < 215)


@pytest.mark.parametrize("camera", ["chase", "overview", "field"])
def test_frame_format(world, camera):
    _start(world)
    frame = Renderer(world, W, H, camera=camera).render(np.array([1.0, 0.0, 1.5]))
    assert frame.dtype == np.uint8 and frame.shape == (H, W, 3) and frame.flags["C_CONTIGUOUS"]
    assert frame.std() > 5  # not a blank image


def test_default_size_and_timing(world):
    _start(world)
    r = Renderer(world)
    assert r.render().shape == (480, 640, 3)
    assert set(r.last_timing) == {"camera_image", "overlay", "total"} and len(r.frame_times) == 1
    assert r.last_timing["overlay"] < r.last_timing["total"]


def test_target_overlay_at_projected_pixel(world):
    _start(world)
    r = Renderer(world, W, H, trail_length=0, hud=False)
    target = np.array([3.0, 1.0, 2.0])
    frame = r.render(target)
    (u, v), = r.project(target[None]).uv
    rows, cols = np.nonzero(red_mask(frame))
    assert len(rows) > 20
    assert abs(cols.mean() + 0.5 - u) < 1.0 and abs(rows.mean() + 0.5 - v) < 1.0
    # without a target there is no red at all (UAV colours keep clear of it)
    assert not red_mask(r.render(None)).any()
    assert all(not (c[0] > 220 and c[1] < 40 and c[2] < 40) for c in uav_colours(64))


def test_cylinder_where_projected(world):
    """TinyRenderer's own pixels agree with the projection the overlays use."""
    _start(world)
    r = Renderer(world, W, H, hud=False)
    frame = r.render()
    x, y, rad, h = CYL
    z = 2.0
    pr = r.project([[x, y, z]])
    (u, v), = pr.uv
    assert pr.in_front[0] and 0 <= u < W and 0 <= v < H
    grey = grey_mask(frame)
    row, col = int(v), int(u)
    assert grey[row - 3:row + 4, col - 3:col + 4].mean() > 0.9
    # the grey run through the centre spans the cylinder's silhouette (tangent points seen from the eye)
    eye = np.array(r.pose.eye)
    d = np.hypot(x - eye[0], y - eye[1])
    half = rad * d / np.sqrt(d ** 2 - rad ** 2)
    (ul, _), (ur, _) = r.project([[x, y - half, z], [x, y + half, z]]).uv
    left, right = sorted((ul, ur))
    run = np.nonzero(grey[row])[0]
    run = run[np.abs(run - col) <= (right - left)]  # the run around the centre only
    assert abs(run.min() - left) <= 3 and abs(run.max() + 1 - right) <= 3
    # the top of the cylinder: grey just below the projected top edge, sky just above it
    (_, v_top), = r.project([[x - rad, y, h]]).uv  # the near top rim point
    assert grey[int(v_top) + 3, col] and not grey[max(int(v_top) - 6, 0), col]


def test_hidden_marker_drawn_as_outline(world):
    _start(world)
    r = Renderer(world, W, H, trail_length=0, hud=False)
    frame = r.render(np.array([CYL[0] + 3.0, 0.0, 2.0]))  # target behind the cylinder
    (u, v), = r.project([[CYL[0] + 3.0, 0.0, 2.0]]).uv
    assert grey_mask(frame)[int(v), int(u)]  # the centre shows the cylinder
    assert red_mask(frame).any()  # the ring is drawn


def test_points_behind_camera_are_skipped(world):
    _start(world)
    pose = CameraPose(eye=(-5.0, 0.0, 3.0), target=(2.0, 0.0, 1.5))
    r = Renderer(world, W, H, camera=pose, trail_length=0, hud=False)
    behind = np.array([-20.0, 0.0, 1.5])
    frame = r.render(behind)
    assert not r.project(behind[None]).in_front[0]
    assert not red_mask(frame).any()
    # a segment from behind the camera to in front is clipped at the near plane, not wrapped
    ua, ub, keep = project_segments([[-20.0, 0.0, 1.5], [-30, 0, 1.5]], [[10.0, 0.0, 1.5], [-40, 0, 1.5]],
                                    r.view_matrix, r.projection_matrix, W, H, r.pose.near)
    assert keep.tolist() == [True, False]
    assert np.all(np.isfinite(ua[0])) and np.all(np.isfinite(ub[0]))


def test_frames_change_when_swarm_moves_and_trails_grow(world):
    _start(world)
    r = Renderer(world, W, H, camera=OverviewCamera(), hud=False)
    first = r.render()
    pos = world.state.pos
    for k in range(1, 25):
        world.step(pos + [0.05 * k, 0.03 * k, 0.0])
    second = r.render()
    assert np.abs(first.astype(int) - second).mean() > 0.5
    assert len(r._uav_hist) == 2
    # a reset of the world (time goes back) clears the trails
    _start(world)
    r.render()
    assert len(r._uav_hist) == 1


def test_determinism_same_state_same_frame(world):
    _start(world)
    target = np.array([2.0, 0.5, 1.5])
    a = Renderer(world, W, H).render(target)
    r = Renderer(world, W, H)
    b = r.render(target)
    c = r.render(target)  # time has not advanced: trails and camera unchanged
    assert np.array_equal(a, b) and np.array_equal(b, c)
    other = World(2, obstacles=np.array([CYL]), dynamics="kinematic", seed=0)
    try:
        other.reset(positions=[[0.0, -0.4, 1.5], [0.0, 0.4, 1.5]])
        assert np.array_equal(Renderer(other, W, H).render(target), a)
    finally:
        other.close()


def test_chase_camera_follows_velocity_smoothly():
    cam = ChaseCamera(time_constant=1.0)
    pos = np.zeros((3, 3)) + [0, 0, 1.5]
    area = (0, -20, 100, 20)
    p0 = cam.pose(SceneState(0.0, pos, np.zeros((3, 3)), None, area))
    assert p0.eye[0] < 0 and abs(p0.eye[1]) < 1e-9 and p0.eye[2] > 1.5  # behind (+x heading) and above
    vy = np.tile([0.0, 1.0, 0.0], (3, 1))
    p1 = cam.pose(SceneState(0.1, pos, vy, None, area))  # a sudden turn to +y: only ~10% of the way
    heading = -(np.array(p1.eye) - pos.mean(0))[:2]
    angle = np.degrees(np.arctan2(heading[1], heading[0]))
    assert 2 < angle < 15
    again = cam.pose(SceneState(0.1, pos, vy, None, area))
    assert again == p1  # no time passed: no change
    for k in range(2, 100):
        p2 = cam.pose(SceneState(0.1 * k, pos, vy, None, area))
    assert abs(p2.eye[0]) < 0.05 and p2.eye[1] < 0  # settled behind the +y motion


def test_fixed_pose_and_errors(world):
    _start(world)
    pose = CameraPose(eye=(-3.0, 0.0, 2.0), target=(0.0, 0.0, 1.5))
    r = Renderer(world, 64, 48, camera=pose)
    assert r.render().shape == (48, 64, 3) and r.pose == pose
    pr = project_points([[0.0, 0.0, 1.5]], pose.view_matrix(), pose.projection_matrix(64, 48), 64, 48)
    assert np.allclose(pr.uv[0], [32, 24], atol=1e-6)  # the look-at point is the image centre
    with pytest.raises(ValueError):
        Renderer(world, camera="fisheye")
    with pytest.raises(ValueError):
        Renderer(world, width=0)
    with pytest.raises(ValueError):
        r.render(np.array([1.0, 2.0]))
    with pytest.raises(ValueError):
        CameraPose(eye=(0, 0, 0), target=(0, 0, 0))
    with pytest.raises(RuntimeError):
        Renderer(world).project([[0, 0, 0]])
