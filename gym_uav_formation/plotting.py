"""Top-down trajectory figures (matplotlib) and a raster top-down picture (OpenCV).

- :func:`plot_topdown` writes, and :func:`topdown_figure` returns, the figure with axes: x / y in
  metres at equal aspect, obstacles as circles (the cylinders seen from above), the target path,
  each UAV's path in its own colour with start / end markers, and a legend. The harness's
  per-controller panels (:func:`gym_uav_formation.harness.figures.trajectory_figure`) draw their
  axes with the same :func:`draw_topdown_axes`.
- :func:`draw_topdown` / :func:`world_to_pixels` draw a BGR raster picture with OpenCV, for
  composing onto images (``examples/sensor_picture.py`` draws the sensor footprint on it). It is
  not a plot; figures with axes use matplotlib.

matplotlib is imported inside the functions that draw, never when this module is imported, so
importing the simulator or stepping an env does not load it. Figures are drawn headless on an Agg
canvas of their own (no pyplot), which leaves the caller's matplotlib backend and figures alone.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Optional, Sequence

import cv2
import numpy as np

from gym_uav_formation.sim.obstacles import CylinderField

if TYPE_CHECKING:  # pragma: no cover - typing only
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["plot_topdown", "topdown_figure", "draw_topdown_axes", "topdown_legend_handles", "uav_colours",
           "new_figure", "save_figure", "draw_topdown", "world_to_pixels"]

#: UAVs up to this many get one legend entry each; more share one entry.
LEGEND_MAX_UAVS = 10
OBSTACLE_FACE, OBSTACLE_EDGE, TARGET_COLOUR = "0.78", "0.35", "k"


# ------------------------------------------------------------------------------------ matplotlib
def new_figure(figsize: tuple[float, float], dpi: float = 100) -> "Figure":
    """A headless matplotlib Figure on its own Agg canvas, laid out with constrained layout."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained", facecolor="white")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: "Figure", path: str | Path) -> Path:
    """Write ``fig`` as a PNG to ``path`` (parents created) and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", dpi=fig.dpi, facecolor="white", bbox_inches="tight", pad_inches=0.1)
    return path


def uav_colours(n: int) -> list[tuple[float, float, float, float]]:
    """One RGBA colour per UAV: tab10 up to 10 UAVs, tab20 up to 20, then evenly spaced turbo."""
    from matplotlib import colormaps

    if n <= 10:
        return [colormaps["tab10"](i) for i in range(n)]
    if n <= 20:
        return [colormaps["tab20"](i) for i in range(n)]
    return [colormaps["turbo"](v) for v in np.linspace(0.05, 0.95, n)]


def _check(times: np.ndarray, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    positions = np.asarray(positions, dtype=float)
    times = np.asarray(times, dtype=float)
    if positions.ndim != 3 or positions.shape[0] != times.shape[0] or positions.shape[0] == 0:
        raise ValueError("positions must be (T, N, 3) with T = len(times) > 0")
    return times, positions


def _auto_area(field: CylinderField, positions: np.ndarray, target: Optional[np.ndarray] = None,
               pad: float = 1.0) -> tuple[float, float, float, float]:
    """Bounding box (xmin, ymin, xmax, ymax) of paths, target and obstacles, ``pad`` metres wider."""
    pts = [np.asarray(positions, float)[..., :2].reshape(-1, 2)]
    if target is not None:
        pts.append(np.asarray(target, float)[:, :2])
    if len(field):
        pts += [field.xy - field.radius[:, None], field.xy + field.radius[:, None]]
    allp = np.concatenate(pts)
    lo, hi = allp.min(0) - pad, allp.max(0) + pad
    return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


def topdown_legend_handles(num_uavs: int, target: bool = True, obstacles: bool = True) -> list:
    """Legend proxies shared by every top-down panel: obstacles, target, UAV colours, start, end."""
    from matplotlib.lines import Line2D

    handles = []
    if obstacles:
        handles.append(Line2D([], [], ls="", marker="o", ms=11, mfc=OBSTACLE_FACE, mec=OBSTACLE_EDGE,
                              label="obstacle (cylinder)"))
    if target:
        handles.append(Line2D([], [], color=TARGET_COLOUR, ls="--", lw=1.4, label="target path"))
    colours = uav_colours(num_uavs)
    if num_uavs <= LEGEND_MAX_UAVS:
        handles += [Line2D([], [], color=c, lw=2.0, label=f"UAV {i}") for i, c in enumerate(colours)]
    else:
        handles.append(Line2D([], [], color=colours[0], lw=2.0, label=f"UAV paths ({num_uavs}, one colour each)"))
    handles += [Line2D([], [], ls="", marker="o", ms=6, mfc="white", mec="k", label="start"),
                Line2D([], [], ls="", marker="s", ms=6, mfc="white", mec="k", label="end")]
    return handles


def draw_topdown_axes(ax: "Axes", field: CylinderField, times: np.ndarray, positions: np.ndarray,
                      target: Optional[np.ndarray] = None, area: Optional[tuple[float, float, float, float]] = None,
                      title: str = "", field_area: Optional[tuple[float, float, float, float]] = None) -> "Axes":
    """Draw one top-down view into ``ax`` (no legend: see :func:`topdown_legend_handles`).

    Args:
        times: (T,) seconds; positions: (T, N, 3) metres; target: (T', 3) or None.
        area: (xmin, ymin, xmax, ymax) shown; default the bounding box of everything, 1 m wider.
        field_area: the obstacle field's (xmin, ymin, xmax, ymax), outlined dotted when given.
    """
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle, Rectangle

    times, positions = _check(times, positions)
    if area is None:
        area = _auto_area(field, positions, target)
    xmin, ymin, xmax, ymax = (float(v) for v in area)
    if field_area is not None:
        fx0, fy0, fx1, fy1 = (float(v) for v in field_area)
        ax.add_patch(Rectangle((fx0, fy0), fx1 - fx0, fy1 - fy0, fill=False, ec="0.55", lw=0.8, ls=":", zorder=0))
    if len(field):
        circles = [Circle((float(x), float(y)), float(r)) for (x, y), r in zip(field.xy, field.radius)]
        ax.add_collection(PatchCollection(circles, facecolor=OBSTACLE_FACE, edgecolor=OBSTACLE_EDGE, linewidth=0.6,
                                          zorder=1))
    if target is not None:
        tgt = np.asarray(target, dtype=float)
        ax.plot(tgt[:, 0], tgt[:, 1], color=TARGET_COLOUR, ls="--", lw=1.4, zorder=3)
    colours = uav_colours(positions.shape[1])
    for i, c in enumerate(colours):
        ax.plot(positions[:, i, 0], positions[:, i, 1], color=c, lw=1.6, zorder=2, solid_capstyle="round")
    ax.scatter(positions[0, :, 0], positions[0, :, 1], marker="o", s=30, c=colours, edgecolors="k", linewidths=0.7,
               zorder=4)
    ax.scatter(positions[-1, :, 0], positions[-1, :, 1], marker="s", s=30, c=colours, edgecolors="k", linewidths=0.7,
               zorder=4)
    ax.text(0.005, 0.985, f"t = {times[0]:g} to {times[-1]:g} s", transform=ax.transAxes, ha="left", va="top",
            fontsize=8, zorder=5, bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.8))
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, lw=0.4, alpha=0.4)
    if title:
        ax.set_title(title, fontsize=10)
    return ax


def _axes_inches(area: Sequence[float], px_per_m: float, dpi: float) -> tuple[float, float]:
    """Axes size (w, h) in inches for ``area`` at ``px_per_m``, kept between 3 and 24 inches wide."""
    w_m, h_m = max(area[2] - area[0], 1e-6), max(area[3] - area[1], 1e-6)
    w = float(np.clip(w_m * px_per_m / dpi, 3.0, 24.0))
    return w, float(np.clip(w * h_m / w_m, 1.5, 24.0))


def topdown_figure(field: CylinderField, times: np.ndarray, positions: np.ndarray, target: Optional[np.ndarray] = None,
                   area: Optional[tuple[float, float, float, float]] = None, px_per_m: float = 12.0, title: str = "",
                   dpi: float = 100) -> "Figure":
    """The top-down trajectory figure (see the module docstring) as a matplotlib Figure.

    Args:
        times: (T,) seconds; positions: (T, N, 3) metres; target: (T', 3) or None.
        area: (xmin, ymin, xmax, ymax) shown; default the bounding box of everything.
        px_per_m: scale that sizes the figure (the axes are about ``px_per_m`` pixels a metre).
    """
    times, positions = _check(times, positions)
    if area is None:
        area = _auto_area(field, positions, target)
    w, h = _axes_inches(area, px_per_m, dpi)
    fig = new_figure((w + 3.2, h + 1.0), dpi=dpi)
    ax = fig.add_subplot()
    draw_topdown_axes(ax, field, times, positions, target, area=area, title=title)
    fig.legend(handles=topdown_legend_handles(positions.shape[1], target is not None, len(field) > 0),
               loc="outside right upper", fontsize=9, frameon=False)
    return fig


def plot_topdown(path: str | Path, field: CylinderField, times: np.ndarray, positions: np.ndarray,
                 target: Optional[np.ndarray] = None, **kw) -> Path:
    """Write :func:`topdown_figure`'s figure (``**kw``: area, px_per_m, title, dpi) to ``path`` (PNG)."""
    return save_figure(topdown_figure(field, times, positions, target, **kw), path)


# ---------------------------------------------------------------------------- OpenCV raster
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
    """Top-down BGR raster picture (OpenCV, no axes) to compose onto images: obstacles as grey circles,
    UAV paths coloured by time, target dashed red. Figures with axes use :func:`topdown_figure`.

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
