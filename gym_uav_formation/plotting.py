"""Headless top-down trajectory pictures drawn with OpenCV (no display, no matplotlib)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import cv2
import numpy as np

from gym_uav_formation.sim.obstacles import CylinderField


def plot_topdown(path: str | Path, field: CylinderField, times: np.ndarray, positions: np.ndarray, target: Optional[np.ndarray] = None, **kw) -> Path:
    """Write :func:`draw_topdown`'s picture to ``path`` (PNG) and return the path."""
    img = draw_topdown(field, times, positions, target, **kw)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), img):
        raise OSError(f"could not write {path}")
    return path


def world_to_pixels(xy: np.ndarray, area: tuple[float, float, float, float], px_per_m: float, margin: int = 30) -> np.ndarray:
    """Map world x-y (..., 2) to integer pixel (u, v) of a :func:`draw_topdown` image (y up)."""
    xmin, _, _, ymax = area
    u = margin + (xy[..., 0] - xmin) * px_per_m
    v = margin + (ymax - xy[..., 1]) * px_per_m
    return np.stack([u, v], -1).round().astype(np.int32)


def draw_topdown(
    field: CylinderField,
    times: np.ndarray,
    positions: np.ndarray,
    target: Optional[np.ndarray] = None,
    area: Optional[tuple[float, float, float, float]] = None,
    px_per_m: float = 12.0,
    title: str = "",
    dash_m: float = 1.0,
    time_bar: bool = True,
) -> np.ndarray:
    """Top-down BGR picture: obstacles as grey circles, UAV paths coloured by time, target dashed red.

    Args:
        times: (T,) seconds; positions: (T, N, 3) metres; target: (T, 3) or None.
        area: (xmin, ymin, xmax, ymax) to draw; default the bounding box of everything.
    """
    positions = np.asarray(positions, dtype=float)
    times = np.asarray(times, dtype=float)
    if positions.ndim != 3 or positions.shape[0] != times.shape[0]:
        raise ValueError("positions must be (T, N, 3) with T = len(times)")
    if area is None:
        pts = [positions[..., :2].reshape(-1, 2)]
        if len(field):
            pts += [field.xy - field.radius[:, None], field.xy + field.radius[:, None]]
        allp = np.concatenate(pts)
        area = (*(allp.min(0) - 1.0), *(allp.max(0) + 1.0))
    xmin, ymin, xmax, ymax = area
    margin, bar_h = 30, (40 if time_bar else 0)
    W = int(round((xmax - xmin) * px_per_m)) + 2 * margin
    H = int(round((ymax - ymin) * px_per_m)) + 2 * margin + bar_h
    img = np.full((H, W, 3), 255, np.uint8)

    def to_px(xy: np.ndarray) -> np.ndarray:
        return world_to_pixels(xy, area, px_per_m, margin)

    cv2.rectangle(img, tuple(to_px(np.array([xmin, ymax]))), tuple(to_px(np.array([xmax, ymin]))), (200, 200, 200), 1)
    for (x, y), r in zip(field.xy, field.radius):
        c = tuple(int(v) for v in to_px(np.array([x, y])))
        rad = max(1, int(round(r * px_per_m)))
        cv2.circle(img, c, rad, (150, 150, 150), -1, cv2.LINE_AA)
        cv2.circle(img, c, rad, (90, 90, 90), 1, cv2.LINE_AA)

    span = max(times[-1] - times[0], 1e-9) if len(times) > 1 else 1.0
    levels = ((times - times[0]) / span * 255).astype(np.uint8)
    colours = cv2.applyColorMap(levels.reshape(-1, 1), cv2.COLORMAP_VIRIDIS).reshape(-1, 3)
    px = to_px(positions[..., :2])  # (T, N, 2)
    for k in range(1, len(times)):
        col = tuple(int(v) for v in colours[k])
        for i in range(positions.shape[1]):
            cv2.line(img, tuple(px[k - 1, i]), tuple(px[k, i]), col, 2, cv2.LINE_AA)
    if target is not None:
        target = np.asarray(target, dtype=float)
        tp = to_px(target[:, :2])
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(target[:, :2], axis=0), axis=1))])
        for k in range(1, len(tp)):
            if int(arc[k] // dash_m) % 2 == 0:  # dashed: on for dash_m metres, off for dash_m
                cv2.line(img, tuple(tp[k - 1]), tuple(tp[k]), (0, 0, 220), 2, cv2.LINE_AA)

    font = cv2.FONT_HERSHEY_SIMPLEX
    if title:
        cv2.putText(img, title, (margin, 20), font, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    if not time_bar:
        return img
    y0 = H - bar_h + 8
    bar = cv2.applyColorMap(np.linspace(0, 255, W - 2 * margin).astype(np.uint8).reshape(1, -1), cv2.COLORMAP_VIRIDIS)
    img[y0:y0 + 10, margin:W - margin] = np.repeat(bar, 10, axis=0)
    cv2.putText(img, f"t = {times[0]:.0f} s", (margin, y0 + 26), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, f"{times[-1]:.0f} s", (W - margin - 45, y0 + 26), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return img
