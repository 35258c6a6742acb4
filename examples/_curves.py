"""A training curve as a PNG (OpenCV, no plotting library needed), shared by the training scripts."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import cv2
import numpy as np


def line_plot(x: Sequence[float], y: Sequence[float], title: str, out_png: Path, marks: Sequence[float] = ()) -> None:
    """``y`` against ``x`` in a framed 720x420 image with the title, the y range and the last x;
    ``marks`` draws vertical lines at those x (e.g. DAgger round boundaries)."""
    W, H, m = 720, 420, 50
    img = np.full((H, W, 3), 255, np.uint8)
    cv2.putText(img, title, (m, 25), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x) >= 2:
        lo, hi = y.min(), y.max() if y.max() > y.min() else y.min() + 1
        span = max(x.max() - x.min(), 1e-9)
        to_px = lambda v: int(m + (v - x.min()) / span * (W - 2 * m))  # noqa: E731
        for v in marks:
            cv2.line(img, (to_px(v), m), (to_px(v), H - m), (210, 210, 210), 1)
        px = np.array([to_px(v) for v in x])
        py = (H - m - (y - lo) / (hi - lo) * (H - 2 * m)).astype(int)
        cv2.polylines(img, [np.stack([px, py], 1)], False, (200, 90, 30), 2, cv2.LINE_AA)
        for val, yy in ((hi, m), (lo, H - m)):
            cv2.putText(img, f"{val:.3g}", (5, yy + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.putText(img, f"{x.max():.0f}", (W - m - 40, H - m + 20), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.rectangle(img, (m, m), (W - m, H - m), (180, 180, 180), 1)
    cv2.imwrite(str(out_png), img)
