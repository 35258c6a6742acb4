"""Headless figures drawn with OpenCV (no matplotlib): per-method trajectories and bar charts.

- :func:`trajectory_figure`: one top-down panel per controller (the paper's Fig. 4), drawn with
  :func:`gym_uav_formation.plotting.draw_topdown` from harness trajectories;
- :func:`bar_chart`: one small panel per metric, a bar with a ±std whisker per category
  (cross-scale results over N, formation definitions).
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Optional, Sequence

import cv2
import numpy as np

from gym_uav_formation.plotting import draw_topdown
from gym_uav_formation.sim.obstacles import CylinderField

__all__ = ["trajectory_figure", "bar_chart", "tile"]

FONT = cv2.FONT_HERSHEY_SIMPLEX
PALETTE = [(180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148), (75, 86, 140), (194, 119, 227)]


def _write(path: str | Path, img: np.ndarray) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), img):
        raise OSError(f"could not write {path}")
    return path


def tile(images: Sequence[np.ndarray], cols: Optional[int] = None, pad: int = 10) -> np.ndarray:
    """Grid of BGR images (white padding), ``cols`` per row (default: all in one row up to 3)."""
    if not images:
        raise ValueError("nothing to tile")
    cols = cols or min(len(images), 3)
    h = max(im.shape[0] for im in images)
    w = max(im.shape[1] for im in images)
    rows = -(-len(images) // cols)
    out = np.full((rows * (h + pad) + pad, cols * (w + pad) + pad, 3), 255, np.uint8)
    for k, im in enumerate(images):
        r, c = divmod(k, cols)
        y, x = pad + r * (h + pad), pad + c * (w + pad)
        out[y:y + im.shape[0], x:x + im.shape[1]] = im
    return out


def trajectory_figure(path: str | Path, panels: Sequence[tuple[str, Mapping]], cols: Optional[int] = None,
                      px_per_m: float = 6.0, max_outside: float = 5.0) -> Path:
    """One top-down panel per ``(title, trajectory)`` (harness ``result["trajectory"]``), tiled into a PNG.

    Panels share the drawn area (the union of their field areas and paths), so they compare directly.
    Paths widen it by at most ``max_outside`` metres beyond the field: one UAV that flew off would
    otherwise shrink every panel (the rest of its path is cut at the frame).
    """
    if not panels:
        raise ValueError("no trajectories to draw")
    boxes = []
    for _, tr in panels:
        pos = np.asarray(tr["positions"])[..., :2].reshape(-1, 2)
        x0, y0, x1, y1 = tr["area"]
        boxes.append([min(x0, pos[:, 0].min() - 1), min(y0, pos[:, 1].min() - 1),
                      max(x1, pos[:, 0].max() + 1), max(y1, pos[:, 1].max() + 1)])
    b = np.asarray(boxes)
    field = np.asarray([tr["area"] for _, tr in panels], dtype=float)
    lo, hi = field[:, :2].min(axis=0) - max_outside, field[:, 2:].max(axis=0) + max_outside
    area = (max(b[:, 0].min(), lo[0]), max(b[:, 1].min(), lo[1]), min(b[:, 2].max(), hi[0]), min(b[:, 3].max(), hi[1]))
    images = [draw_topdown(CylinderField(np.asarray(tr["obstacles"])), np.asarray(tr["times"]), np.asarray(tr["positions"]),
                           np.asarray(tr["targets"]), area=area, px_per_m=px_per_m, title=title) for title, tr in panels]
    return _write(path, tile(images, cols or (1 if area[2] - area[0] > 2.0 * (area[3] - area[1]) else None)))


def _bar_panel(title: str, categories: Sequence[str], means: Sequence[float], stds: Sequence[float],
               size: tuple[int, int] = (360, 260)) -> np.ndarray:
    W, H = size
    img = np.full((H, W, 3), 255, np.uint8)
    left, right, top, bottom = 50, 10, 30, 40
    cv2.putText(img, title, (left - 40, 18), FONT, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    m = np.nan_to_num(np.asarray(means, float), nan=0.0, posinf=0.0, neginf=0.0)
    s = np.nan_to_num(np.asarray(stds, float), nan=0.0, posinf=0.0, neginf=0.0)
    lo = min(0.0, float((m - s).min()))
    hi = max(float((m + s).max()), lo + 1e-9)
    hi += 0.08 * (hi - lo)

    def y_of(v: float) -> int:
        return int(round(H - bottom - (v - lo) / (hi - lo) * (H - top - bottom)))

    cv2.line(img, (left, top), (left, H - bottom), (0, 0, 0), 1)
    cv2.line(img, (left, y_of(0.0)), (W - right, y_of(0.0)), (0, 0, 0), 1)
    for v in (lo, hi):
        cv2.putText(img, f"{v:.3g}", (2, y_of(v) + 4), FONT, 0.35, (80, 80, 80), 1, cv2.LINE_AA)
    n = len(categories)
    slot = (W - left - right) / max(n, 1)
    for k, (name, mean, std) in enumerate(zip(categories, m, s)):
        x0 = int(left + k * slot + 0.2 * slot)
        x1 = int(left + (k + 1) * slot - 0.2 * slot)
        cv2.rectangle(img, (x0, y_of(mean)), (x1, y_of(0.0)), PALETTE[k % len(PALETTE)], -1)
        xc = (x0 + x1) // 2
        if std > 0:
            cv2.line(img, (xc, y_of(mean - std)), (xc, y_of(mean + std)), (0, 0, 0), 1, cv2.LINE_AA)
            for v in (mean - std, mean + std):
                cv2.line(img, (xc - 4, y_of(v)), (xc + 4, y_of(v)), (0, 0, 0), 1, cv2.LINE_AA)
        cv2.putText(img, f"{mean:.3g}", (x0, max(top, y_of(mean + std) - 4)), FONT, 0.35, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.putText(img, str(name)[:12], (x0 - 4, H - bottom + 16), FONT, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def bar_chart(path: str | Path, categories: Sequence[str], metrics: Mapping[str, tuple[Sequence[float], Sequence[float]]],
              title: str = "", cols: Optional[int] = None) -> Path:
    """One panel per ``metric label -> (means, stds)`` over ``categories``; tiled PNG with a title line."""
    if not metrics:
        raise ValueError("no metrics to chart")
    panels = [_bar_panel(label, categories, *ms) for label, ms in metrics.items()]
    body = tile(panels, cols)
    if not title:
        return _write(path, body)
    head = np.full((30, body.shape[1], 3), 255, np.uint8)
    cv2.putText(head, title, (10, 20), FONT, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    return _write(path, np.vstack([head, body]))
