"""Camera poses, OpenGL-style matrices, point projection, and the camera rigs that follow a swarm.

Conventions (the same as PyBullet's ``computeViewMatrix`` / ``computeProjectionMatrixFOV``):

* World frame z up, metres. Matrices are 16-tuples in column-major order, as PyBullet takes them.
* Pixel coordinates ``(u, v)`` are continuous: ``u`` grows to the right, ``v`` downwards, and the
  centre of pixel ``(row, col)`` is ``(col + 0.5, row + 0.5)``.
* A point is *in front* of the camera when its clip-space ``w`` (the distance along the viewing
  axis) exceeds the near plane. Points behind the camera are never drawn.

A camera *rig* turns the swarm state into a :class:`CameraPose` once per frame. Rigs smooth in
simulated time (``1 - exp(-dt / time_constant)`` per update), so a frame depends only on the
world's state history, never on wall-clock time, and calling a rig twice at the same time
returns the same pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Optional, Sequence

import numpy as np
import pybullet as p

_UP = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class CameraPose:
    """Where a pinhole camera is and where it looks (world frame, metres; ``fov`` vertical, degrees)."""

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float] = _UP
    fov: float = 60.0
    near: float = 0.1
    far: float = 250.0

    def __post_init__(self) -> None:
        eye, target = np.asarray(self.eye, float), np.asarray(self.target, float)
        if eye.shape != (3,) or target.shape != (3,) or not (np.all(np.isfinite(eye)) and np.all(np.isfinite(target))):
            raise ValueError(f"eye and target must be finite 3-vectors, got {self.eye!r}, {self.target!r}")
        if np.linalg.norm(target - eye) < 1e-9:
            raise ValueError("camera eye and target coincide")
        if not (0.0 < self.fov < 180.0) or not (0.0 < self.near < self.far):
            raise ValueError(f"need 0 < fov < 180 and 0 < near < far, got fov={self.fov}, near={self.near}, far={self.far}")
        object.__setattr__(self, "eye", tuple(float(v) for v in eye))
        object.__setattr__(self, "target", tuple(float(v) for v in target))
        object.__setattr__(self, "up", tuple(float(v) for v in self.up))

    def view_matrix(self) -> tuple[float, ...]:
        return tuple(p.computeViewMatrix(self.eye, self.target, self.up))

    def projection_matrix(self, width: int, height: int) -> tuple[float, ...]:
        return tuple(p.computeProjectionMatrixFOV(self.fov, width / height, self.near, self.far))

    def focal_px(self, height: int) -> float:
        """Focal length in pixels (vertical), to size markers by their distance."""
        return 0.5 * height / math.tan(math.radians(self.fov) / 2)


def _mat(m: Sequence[float]) -> np.ndarray:
    """A PyBullet column-major 16-tuple as a 4x4 numpy matrix acting on column vectors."""
    return np.asarray(m, dtype=np.float64).reshape(4, 4).T


class Projection(NamedTuple):
    """Projected points: ``uv`` (M, 2) pixels, ``depth`` (M,) metres along the view axis, ``in_front`` (M,) bool."""

    uv: np.ndarray
    depth: np.ndarray
    in_front: np.ndarray


def to_clip(points, view: Sequence[float], proj: Sequence[float]) -> np.ndarray:
    """World points (M, 3) to homogeneous clip coordinates (M, 4)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    h = np.concatenate([pts, np.ones((len(pts), 1))], axis=1)
    return h @ (_mat(proj) @ _mat(view)).T


def clip_to_pixels(clip: np.ndarray, width: int, height: int) -> np.ndarray:
    w = clip[:, 3:4]
    w = np.where(np.abs(w) < 1e-12, 1e-12, w)
    ndc = clip[:, :2] / w
    return np.stack([(ndc[:, 0] + 1.0) * 0.5 * width, (1.0 - ndc[:, 1]) * 0.5 * height], axis=1)


def project_points(points, view: Sequence[float], proj: Sequence[float], width: int, height: int,
                   near: float = 0.1) -> Projection:
    """Project world points with the same matrices the renderer used.

    Points with ``depth <= near`` are behind (or too close to) the camera: their ``uv`` is
    meaningless and ``in_front`` is False. Points outside the image keep their (off-image) ``uv``.
    """
    clip = to_clip(points, view, proj)
    depth = clip[:, 3].copy()
    return Projection(clip_to_pixels(clip, width, height), depth, depth > near)


def project_segments(points_a, points_b, view, proj, width: int, height: int, near: float = 0.1,
                     margin: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Project 3D segments, clipped at the near plane and to the image (plus ``margin`` times its size).

    Returns ``(uv_a (M, 2), uv_b (M, 2), keep (M,) bool)``; segments wholly behind the camera or
    outside the enlarged image have ``keep`` False. Clipping in clip space keeps the lines straight
    where a segment passes behind the camera, instead of wrapping around through infinity.
    """
    ca, cb = to_clip(points_a, view, proj), to_clip(points_b, view, proj)
    wa, wb = ca[:, 3], cb[:, 3]
    keep = (wa > near) | (wb > near)
    denom = np.where(np.abs(wb - wa) < 1e-12, 1e-12, wb - wa)
    t = np.clip((near - wa) / denom, 0.0, 1.0)[:, None]
    hit = ca + t * (cb - ca)
    ca = np.where((wa <= near)[:, None], hit, ca)
    cb = np.where((wb <= near)[:, None], hit, cb)
    ua, ub = clip_to_pixels(ca, width, height), clip_to_pixels(cb, width, height)
    # Liang-Barsky against the enlarged image rectangle (keeps cv2's integer coordinates small)
    lo = np.array([-margin * width, -margin * height])
    hi = np.array([(1 + margin) * width, (1 + margin) * height])
    d = ub - ua
    t0, t1 = np.zeros(len(ua)), np.ones(len(ua))
    for k in range(2):
        for pk, qk in ((-d[:, k], ua[:, k] - lo[k]), (d[:, k], hi[k] - ua[:, k])):
            parallel = np.abs(pk) < 1e-12
            keep &= ~(parallel & (qk < 0))
            r = np.where(parallel, 0.0, qk / np.where(parallel, 1.0, pk))
            t0 = np.where(~parallel & (pk < 0), np.maximum(t0, r), t0)
            t1 = np.where(~parallel & (pk > 0), np.minimum(t1, r), t1)
    keep &= t0 <= t1
    return ua + t0[:, None] * d, ua + t1[:, None] * d, keep


# ---------------------------------------------------------------------------------------- rigs
@dataclass(frozen=True)
class SceneState:
    """What a camera rig may look at for one frame."""

    time: float  # simulated seconds
    pos: np.ndarray  # (N, 3) UAV positions
    vel: np.ndarray  # (N, 3) UAV velocities
    target: Optional[np.ndarray]  # (3,) or None
    area: tuple[float, float, float, float]  # obstacle field (xmin, ymin, xmax, ymax)


def _unit2(v: np.ndarray) -> Optional[np.ndarray]:
    n = float(np.hypot(v[0], v[1]))
    return None if n < 1e-9 else np.array([v[0] / n, v[1] / n])


class CameraRig:
    """Base class: ``pose(scene)`` once per frame; ``reset()`` forgets the smoothing state."""

    name = "custom"

    def reset(self) -> None:
        self._t: Optional[float] = None

    def _alpha(self, t: float, time_constant: float) -> float:
        """Blend factor for this update: 1 on the first call, 0 when time has not advanced."""
        prev = getattr(self, "_t", None)
        if prev is None or t < prev:  # first frame, or the world was reset
            self._t = t
            return 1.0
        dt = t - prev
        self._t = t
        return 1.0 if time_constant <= 0 else 1.0 - math.exp(-dt / time_constant)

    def pose(self, scene: SceneState) -> CameraPose:  # pragma: no cover - interface
        raise NotImplementedError


class FixedCamera(CameraRig):
    """A camera that never moves."""

    name = "fixed"

    def __init__(self, pose: CameraPose) -> None:
        self._pose = pose
        self.reset()

    def pose(self, scene: SceneState) -> CameraPose:
        return self._pose


class ChaseCamera(CameraRig):
    """Behind and above the swarm centroid, looking along the direction of travel.

    The heading is the swarm's mean horizontal velocity when it exceeds ``min_speed``, else the
    horizontal direction from the centroid to the target, else the previous heading (+x at
    first: the paper's target moves along +x). Heading and swarm spread are low-pass filtered
    with ``time_constant`` (simulated seconds) so the view does not jitter; the centroid itself is
    followed exactly, so the swarm stays centred. The distance grows with the swarm's spread
    (largest UAV or target distance from the centroid), so large swarms stay in view.
    """

    name = "chase"

    def __init__(self, distance: float = 5.0, height: float = 2.5, lookahead: float = 2.0, fov: float = 60.0,
                 time_constant: float = 0.8, min_speed: float = 0.2, spread_gain: float = 1.6) -> None:
        self.distance, self.height, self.lookahead, self.fov = distance, height, lookahead, fov
        self.time_constant, self.min_speed, self.spread_gain = time_constant, min_speed, spread_gain
        self.reset()

    def reset(self) -> None:
        super().reset()
        self._heading = np.array([1.0, 0.0])
        self._spread: Optional[float] = None

    def pose(self, scene: SceneState) -> CameraPose:
        c = scene.pos.mean(axis=0)
        wanted = None
        v = scene.vel.mean(axis=0)
        if np.hypot(v[0], v[1]) > self.min_speed:
            wanted = _unit2(v)
        elif scene.target is not None:
            d = np.asarray(scene.target, float) - c
            if np.hypot(d[0], d[1]) > 0.3:
                wanted = _unit2(d)
        pts = scene.pos if scene.target is None else np.vstack([scene.pos, np.asarray(scene.target, float)[None]])
        spread = float(np.max(np.linalg.norm(pts - c, axis=1)))
        a = self._alpha(scene.time, self.time_constant)
        if wanted is not None:
            h = self._heading + a * (wanted - self._heading)
            self._heading = _unit2(h) if _unit2(h) is not None else wanted
        self._spread = spread if self._spread is None else self._spread + a * (spread - self._spread)
        h3 = np.array([*self._heading, 0.0])
        back = self.distance + self.spread_gain * self._spread
        up = self.height + 0.5 * self.spread_gain * self._spread
        eye = c - back * h3 + np.array([0.0, 0.0, up])
        return CameraPose(tuple(eye), tuple(c + self.lookahead * h3), fov=self.fov)


class OverviewCamera(CameraRig):
    """A high oblique view of the swarm and target neighbourhood, from a fixed compass direction.

    It looks down at ``elevation`` degrees (65) from the side of the course (``azimuth`` is the compass
    direction the camera looks towards, degrees from +x; the default 60 puts the camera on the -y,
    -x side, so +x travel runs left to right). The focus (midpoint of the swarm centroid and the
    target) and the distance (enough for the group's bounding radius, at least ``min_distance``)
    are smoothed; the view never rotates, so headings can be compared between frames.
    """

    name = "overview"

    def __init__(self, elevation: float = 65.0, azimuth: float = 60.0, min_distance: float = 16.0, fov: float = 50.0,
                 time_constant: float = 1.5, margin: float = 2.5) -> None:
        self.elevation, self.azimuth, self.min_distance, self.fov = elevation, azimuth, min_distance, fov
        self.time_constant, self.margin = time_constant, margin
        self.reset()

    def reset(self) -> None:
        super().reset()
        self._focus: Optional[np.ndarray] = None
        self._dist: Optional[float] = None

    def pose(self, scene: SceneState) -> CameraPose:
        pts = scene.pos if scene.target is None else np.vstack([scene.pos, np.asarray(scene.target, float)[None]])
        focus = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        radius = float(np.max(np.linalg.norm(pts - focus, axis=1))) + self.margin
        dist = max(self.min_distance, radius / math.tan(math.radians(self.fov) / 2))
        a = self._alpha(scene.time, self.time_constant)
        self._focus = focus if self._focus is None else self._focus + a * (focus - self._focus)
        self._dist = dist if self._dist is None else self._dist + a * (dist - self._dist)
        el, az = math.radians(self.elevation), math.radians(self.azimuth)
        direction = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), -math.sin(el)])
        eye = self._focus - self._dist * direction
        return CameraPose(tuple(eye), tuple(self._focus), fov=self.fov)


class FieldCamera(CameraRig):
    """A static oblique view of the whole obstacle field (its ``area``), from the -y side."""

    name = "field"

    def __init__(self, elevation: float = 50.0, fov: float = 50.0, aspect: float = 4 / 3) -> None:
        self.elevation, self.fov, self.aspect = elevation, fov, aspect
        self.reset()

    def pose(self, scene: SceneState) -> CameraPose:
        xmin, ymin, xmax, ymax = scene.area
        centre = np.array([(xmin + xmax) / 2, (ymin + ymax) / 2, 0.0])
        hfov = 2 * math.atan(math.tan(math.radians(self.fov) / 2) * self.aspect)
        dist = max(0.5 * (xmax - xmin) / math.tan(hfov / 2), 0.5 * (ymax - ymin) / math.tan(math.radians(self.fov) / 2))
        el = math.radians(self.elevation)
        eye = centre + dist * np.array([0.0, -math.cos(el), math.sin(el)])
        return CameraPose(tuple(eye), tuple(centre), fov=self.fov, far=max(250.0, 3 * dist))


CAMERAS = {"chase": ChaseCamera, "overview": OverviewCamera, "field": FieldCamera}


def make_camera(camera) -> CameraRig:
    """A rig from a name in :data:`CAMERAS`, a :class:`CameraRig`, or a fixed :class:`CameraPose`."""
    if isinstance(camera, CameraRig):
        return camera
    if isinstance(camera, CameraPose):
        return FixedCamera(camera)
    if isinstance(camera, str) and camera in CAMERAS:
        return CAMERAS[camera]()
    raise ValueError(f"camera must be one of {sorted(CAMERAS)}, a CameraRig or a CameraPose; got {camera!r}")
