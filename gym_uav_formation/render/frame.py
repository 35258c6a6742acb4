"""RGB frames of a :class:`~gym_uav_formation.sim.World`, headless, with PyBullet's TinyRenderer.

PyBullet draws the scene (ground, cylinders, Crazyflies). The target marker, per-UAV markers,
trails and formation slots are then drawn as a 2D overlay: their 3D world points are projected
with the very view/projection matrices passed to ``getCameraImage`` and drawn with OpenCV. No
body is ever added to the world, so nothing drawn can collide with a UAV or be hit by a ray cast.

Depth handling: points behind the camera are skipped, trail segments are clipped at the near
plane, markers are drawn far-to-near, and a marker hidden behind scene geometry (checked
against the renderer's depth buffer) is drawn as an outline only, so it stays visible through
the obstacle without pretending to be in front of it. Trails are drawn on top of the scene.

Frames are RGB (not OpenCV's BGR), uint8, C-contiguous, shape (height, width, 3).
"""

from __future__ import annotations

import colorsys
import time
from collections import deque
from typing import Optional

import cv2
import numpy as np
import pybullet as p

from gym_uav_formation.render.camera import (CameraPose, Projection, SceneState, make_camera, project_points,
                                             project_segments)

TARGET_RGB = (255, 0, 0)
TARGET_TRAIL_RGB = (235, 120, 120)
# tab10 without its red and grey: distinct from the target, the sky, the ground and the cylinders
_BASE_COLOURS = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (148, 103, 189), (140, 86, 75),
                 (227, 119, 194), (188, 189, 34), (23, 190, 207)]
_SHIFT = 4  # cv2 fixed-point bits: sub-pixel accurate overlay positions
_ONE = 1 << _SHIFT


def uav_colours(n: int) -> list[tuple[int, int, int]]:
    """``n`` RGB colours, one per UAV: tab10 first, then golden-ratio hues that keep clear of red."""
    out = list(_BASE_COLOURS[:n])
    k = 0
    while len(out) < n:
        hue = (0.08 + 0.618033988749895 * k) % 1.0
        k += 1
        if hue < 0.06 or hue > 0.92:  # too close to the target's red
            continue
        r, g, b = colorsys.hsv_to_rgb(hue, 0.75, 0.85)
        out.append((int(r * 255), int(g * 255), int(b * 255)))
    return out


def _fx(x: float) -> int:
    """Continuous pixel coordinate (pixel centres at +0.5) to cv2 fixed point."""
    return int(round((x - 0.5) * _ONE))


class Renderer:
    """Render a :class:`World` from a camera rig, with target, UAV, trail and slot overlays.

    Args:
        world: the world to draw; the renderer only reads it (``state``, ``time``, ``client_id``).
        width, height: frame size in pixels (640x480 by default).
        camera: ``"chase"`` (default), ``"overview"``, ``"field"``, a :class:`CameraRig` or a fixed
            :class:`CameraPose`.
        trail_length: how many past samples of each UAV (and the target) the trails keep; one
            sample is taken per :meth:`render` call in which the world's time has advanced.
            0 turns trails off.
        hud: print the simulated time (and ``text``) in the top-left corner.
        shadows: let TinyRenderer cast shadows (slower, and the overlays do not need it).
        colours: one RGB colour per UAV (default :func:`uav_colours`).

    Attributes after a :meth:`render`: ``pose`` (the :class:`CameraPose`), ``view_matrix``,
    ``projection_matrix``, ``depth`` (metres along the view axis, (H, W) float32; ``far`` where
    nothing was hit), ``last_timing`` (seconds: ``camera_image``, ``overlay``, ``total``) and
    ``frame_times`` (the last 1000 totals).
    """

    def __init__(self, world, width: int = 640, height: int = 480, camera="chase", *, trail_length: int = 64,
                 hud: bool = True, shadows: bool = False, colours: Optional[list] = None) -> None:
        for name, v in (("width", width), ("height", height)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 2:
                raise ValueError(f"{name} must be an integer >= 2, got {v!r}")
        if isinstance(trail_length, bool) or not isinstance(trail_length, (int, np.integer)) or trail_length < 0:
            raise ValueError(f"trail_length must be an integer >= 0, got {trail_length!r}")
        self.world = world
        self.width, self.height = int(width), int(height)
        self.camera = make_camera(camera)
        self.trail_length = int(trail_length)
        self.hud, self.shadows = bool(hud), bool(shadows)
        self.colours = list(colours) if colours is not None else uav_colours(world.num_uavs)
        if len(self.colours) < world.num_uavs:
            raise ValueError(f"need {world.num_uavs} colours, got {len(self.colours)}")
        self._scale = self.height / 480.0
        self.frame_times: deque[float] = deque(maxlen=1000)
        self.pose: Optional[CameraPose] = None
        self.view_matrix = self.projection_matrix = None
        self.depth: Optional[np.ndarray] = None
        self.last_timing: dict[str, float] = {}
        self.reset()

    def reset(self) -> None:
        """Forget trails and camera smoothing (call it after ``world.reset``; a time jump back does it too)."""
        n = max(self.trail_length, 1)
        self._uav_hist: deque[np.ndarray] = deque(maxlen=n)
        self._target_hist: deque[Optional[np.ndarray]] = deque(maxlen=n)
        self._last_time: Optional[float] = None
        self.camera.reset()

    # ------------------------------------------------------------------ public
    def render(self, target_pos=None, *, slots=None, text: Optional[str] = None) -> np.ndarray:
        """One RGB frame (H, W, 3) uint8 of the world's current state.

        Args:
            target_pos: (3,) target position (drawn as a red disc, with a light-red trail) or None.
            slots: optional (N, 3) desired formation positions, drawn as rings in each UAV's colour.
            text: optional caption added to the HUD line.
        """
        t0 = time.perf_counter()
        target = None
        if target_pos is not None:
            target = np.asarray(target_pos, dtype=np.float64).reshape(-1)
            if target.shape != (3,) or not np.all(np.isfinite(target)):
                raise ValueError(f"target_pos must be a finite (3,) position, got {target_pos!r}")
        if slots is not None:
            slots = np.asarray(slots, dtype=np.float64)
            if slots.ndim != 2 or slots.shape[1] != 3:
                raise ValueError(f"slots must be (N, 3), got shape {slots.shape}")
        state, now = self.world.state, float(self.world.time)
        client = self.world.client_id
        if self._last_time is not None and now < self._last_time:
            self.reset()  # the world was reset: a new episode
        if self._last_time is None or now > self._last_time:
            self._uav_hist.append(state.pos.copy())
            self._target_hist.append(None if target is None else target.copy())
            self._last_time = now

        scene = SceneState(now, state.pos, state.vel, target, tuple(self.world.field_config.area))
        pose = self.camera.pose(scene)
        view, proj = pose.view_matrix(), pose.projection_matrix(self.width, self.height)
        t1 = time.perf_counter()
        img = p.getCameraImage(self.width, self.height, viewMatrix=view, projectionMatrix=proj,
                               renderer=p.ER_TINY_RENDERER, shadow=int(self.shadows),
                               flags=p.ER_NO_SEGMENTATION_MASK, physicsClientId=client)
        t2 = time.perf_counter()
        rgba = np.asarray(img[2], dtype=np.uint8).reshape(self.height, self.width, 4)
        frame = np.ascontiguousarray(rgba[..., :3])
        zbuf = np.asarray(img[3], dtype=np.float32).reshape(self.height, self.width)
        near, far = pose.near, pose.far
        self.depth = far * near / (far - (far - near) * zbuf)
        self.pose, self.view_matrix, self.projection_matrix = pose, view, proj

        if self.trail_length > 1:
            self._draw_trails(frame)
        if slots is not None:
            self._draw_slots(frame, slots)
        self._draw_markers(frame, state.pos, target)
        if self.hud:
            self._draw_hud(frame, now, text)
        t3 = time.perf_counter()
        self.last_timing = {"camera_image": t2 - t1, "overlay": t3 - t2, "total": t3 - t0}
        self.frame_times.append(t3 - t0)
        return frame

    def project(self, points) -> Projection:
        """Project world points (M, 3) with the matrices of the last frame."""
        if self.view_matrix is None:
            raise RuntimeError("nothing rendered yet: call render() first")
        return project_points(points, self.view_matrix, self.projection_matrix, self.width, self.height, self.pose.near)

    # ------------------------------------------------------------------ overlays
    def _occluded(self, uv: np.ndarray, depth: np.ndarray, tol: float = 0.3) -> np.ndarray:
        """True where the depth buffer shows geometry more than ``tol`` metres in front of the point."""
        col = np.floor(uv[:, 0]).astype(int)
        row = np.floor(uv[:, 1]).astype(int)
        inside = (col >= 0) & (col < self.width) & (row >= 0) & (row < self.height)
        out = np.zeros(len(uv), dtype=bool)
        out[inside] = self.depth[row[inside], col[inside]] < depth[inside] - tol
        return out

    def _radius(self, depth: float, world_r: float, lo: float, hi: float) -> float:
        r = self.pose.focal_px(self.height) * world_r / max(depth, 1e-6)
        return float(np.clip(r, lo * self._scale, hi * self._scale))

    def _draw_trails(self, frame: np.ndarray) -> None:
        hist = np.asarray(self._uav_hist)  # (T, N, 3)
        if len(hist) >= 2:
            self._polyline_fade(frame, hist, self.colours, max(1, round(2 * self._scale)))
        tgt = [x for x in self._target_hist]
        # the target trail: the longest recent run of samples that all had a target
        run = []
        for x in reversed(tgt):
            if x is None:
                break
            run.append(x)
        if len(run) >= 2:
            self._polyline_fade(frame, np.asarray(run[::-1])[:, None, :], [TARGET_TRAIL_RGB], max(1, round(self._scale)))

    def _polyline_fade(self, frame: np.ndarray, hist: np.ndarray, colours, thickness: int, bands: int = 4) -> None:
        """Draw (T, N, 3) histories as lines fading towards white with age, in ``bands`` steps."""
        T, N = hist.shape[:2]
        a = hist[:-1].reshape(-1, 3)
        b = hist[1:].reshape(-1, 3)
        ua, ub, keep = project_segments(a, b, self.view_matrix, self.projection_matrix, self.width, self.height,
                                        self.pose.near)
        age = np.repeat(np.arange(T - 1)[::-1], N) / max(T - 1, 1)  # 0 newest .. ~1 oldest
        band = np.minimum((age * bands).astype(int), bands - 1)
        uav = np.tile(np.arange(N), T - 1)
        pts = np.stack([ua, ub], axis=1) - 0.5
        pts = np.round(pts * _ONE).astype(np.int32)  # (M, 2, 2) fixed point
        for k in range(bands - 1, -1, -1):  # oldest first, so newer segments end on top
            fade = 0.65 * k / max(bands - 1, 1)
            for i in range(N):
                sel = keep & (band == k) & (uav == i)
                if not np.any(sel):
                    continue
                c = np.asarray(colours[i], float)
                col = tuple(int(v) for v in np.round(c + fade * (255.0 - c)))
                cv2.polylines(frame, list(pts[sel]), False, col, thickness, cv2.LINE_AA, _SHIFT)

    def _draw_slots(self, frame: np.ndarray, slots: np.ndarray) -> None:
        pr = self.project(slots)
        for i in np.argsort(-pr.depth):
            if not pr.in_front[i]:
                continue
            r = self._radius(pr.depth[i], 0.18, 4, 11)
            centre = (_fx(pr.uv[i, 0]), _fx(pr.uv[i, 1]))
            cv2.circle(frame, centre, int(round(r * _ONE)), self.colours[i % len(self.colours)],
                       max(1, round(self._scale)), cv2.LINE_AA, _SHIFT)

    def _draw_markers(self, frame: np.ndarray, uav_pos: np.ndarray, target: Optional[np.ndarray]) -> None:
        """UAV discs and the target disc, far to near; hidden ones as outlines."""
        pts = uav_pos if target is None else np.vstack([uav_pos, target[None]])
        pr = self.project(pts)
        hidden = self._occluded(pr.uv, pr.depth)
        n = len(uav_pos)
        line = max(1, round(self._scale))
        for i in np.argsort(-pr.depth, kind="stable"):
            if not pr.in_front[i]:
                continue
            centre = (_fx(pr.uv[i, 0]), _fx(pr.uv[i, 1]))
            if i < n:
                r, colour, edge = self._radius(pr.depth[i], 0.12, 3, 9), self.colours[i], (30, 30, 30)
            else:
                r, colour, edge = self._radius(pr.depth[i], 0.25, 5, 14), TARGET_RGB, (255, 255, 255)
            rr = int(round(r * _ONE))
            if hidden[i]:
                cv2.circle(frame, centre, rr, colour, line, cv2.LINE_AA, _SHIFT)
            else:
                cv2.circle(frame, centre, rr, colour, -1, cv2.LINE_AA, _SHIFT)
                cv2.circle(frame, centre, rr + _ONE, edge, line, cv2.LINE_AA, _SHIFT)

    def _draw_hud(self, frame: np.ndarray, now: float, text: Optional[str]) -> None:
        msg = f"t = {now:6.2f} s  [{self.camera.name}]" + (f"  {text}" if text else "")
        s = 0.45 * self._scale
        org = (int(8 * self._scale), int(18 * self._scale))
        cv2.putText(frame, msg, org, cv2.FONT_HERSHEY_SIMPLEX, s, (255, 255, 255), max(2, round(3 * self._scale)), cv2.LINE_AA)
        cv2.putText(frame, msg, org, cv2.FONT_HERSHEY_SIMPLEX, s, (20, 20, 20), max(1, round(self._scale)), cv2.LINE_AA)
