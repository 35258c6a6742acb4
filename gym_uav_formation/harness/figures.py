"""Harness figures with matplotlib: per-method trajectories and bar charts.

- :func:`trajectory_figure`: one top-down panel per controller (the paper's Fig. 4), each drawn by
  :func:`gym_uav_formation.plotting.draw_topdown_axes` from harness trajectories, with one legend;
- :func:`bar_chart`: one panel per metric, a bar with a ±std whisker per category
  (cross-scale results over N, formation definitions).

:func:`trajectory_panels_figure` and :func:`bar_chart_figure` return the matplotlib Figure that the
writers save. matplotlib is imported only when a figure is drawn (see :mod:`gym_uav_formation.plotting`).
:func:`tile` composes BGR raster images (OpenCV arrays) into a grid, for pictures that are not plots.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Optional, Sequence

import numpy as np

from gym_uav_formation.plotting import (_axes_inches, draw_topdown_axes, new_figure, save_figure,
                                        topdown_legend_handles)
from gym_uav_formation.sim.obstacles import CylinderField

if TYPE_CHECKING:  # pragma: no cover - typing only
    from matplotlib.figure import Figure

__all__ = ["trajectory_figure", "trajectory_panels_figure", "bar_chart", "bar_chart_figure", "tile"]


def tile(images: Sequence[np.ndarray], cols: Optional[int] = None, pad: int = 10) -> np.ndarray:
    """Grid of BGR raster images (OpenCV arrays, not plots), white padding, ``cols`` per row (default up to 3)."""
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


def _shared_area(panels: Sequence[tuple[str, Mapping]], max_outside: float) -> tuple[float, float, float, float]:
    """The union of the panels' field areas and paths, paths widening it by at most ``max_outside`` m."""
    boxes = []
    for _, tr in panels:
        pos = np.asarray(tr["positions"])[..., :2].reshape(-1, 2)
        x0, y0, x1, y1 = tr["area"]
        boxes.append([min(x0, pos[:, 0].min() - 1), min(y0, pos[:, 1].min() - 1),
                      max(x1, pos[:, 0].max() + 1), max(y1, pos[:, 1].max() + 1)])
    b = np.asarray(boxes)
    field = np.asarray([tr["area"] for _, tr in panels], dtype=float)
    lo, hi = field[:, :2].min(axis=0) - max_outside, field[:, 2:].max(axis=0) + max_outside
    return (float(max(b[:, 0].min(), lo[0])), float(max(b[:, 1].min(), lo[1])),
            float(min(b[:, 2].max(), hi[0])), float(min(b[:, 3].max(), hi[1])))


def trajectory_panels_figure(panels: Sequence[tuple[str, Mapping]], cols: Optional[int] = None, px_per_m: float = 6.0,
                             max_outside: float = 5.0, dpi: float = 100) -> "Figure":
    """The Figure :func:`trajectory_figure` writes: one top-down axes per panel, one legend on the right."""
    if not panels:
        raise ValueError("no trajectories to draw")
    area = _shared_area(panels, max_outside)
    if cols is None:  # a wide field: panels stacked in one column; otherwise up to 3 a row
        cols = 1 if area[2] - area[0] > 2.0 * (area[3] - area[1]) else min(len(panels), 3)
    rows = -(-len(panels) // cols)
    w, h = _axes_inches(area, px_per_m, dpi)
    fig = new_figure((cols * (w + 0.9) + 2.6, rows * (h + 0.9)), dpi=dpi)
    axes = fig.subplots(rows, cols, squeeze=False, sharex=True, sharey=True)
    for k, ax in enumerate(axes.flat):
        if k >= len(panels):
            ax.set_visible(False)
            continue
        title, tr = panels[k]
        draw_topdown_axes(ax, CylinderField(np.asarray(tr["obstacles"])), np.asarray(tr["times"]),
                          np.asarray(tr["positions"]), np.asarray(tr["targets"]), area=area, title=title,
                          field_area=tuple(tr["area"]))
        ax.tick_params(labelbottom=True, labelleft=True)  # shared axes, but every panel keeps its tick labels
    num_uavs = max(np.asarray(tr["positions"]).shape[1] for _, tr in panels)
    has_obstacles = any(np.size(tr["obstacles"]) for _, tr in panels)
    fig.legend(handles=topdown_legend_handles(num_uavs, True, has_obstacles), loc="outside right upper", fontsize=9,
               frameon=False)
    return fig


def trajectory_figure(path: str | Path, panels: Sequence[tuple[str, Mapping]], cols: Optional[int] = None,
                      px_per_m: float = 6.0, max_outside: float = 5.0) -> Path:
    """One top-down panel per ``(title, trajectory)`` (harness ``result["trajectory"]``), written as a PNG.

    Panels share the drawn area (the union of their field areas and paths), so they compare directly.
    Paths widen it by at most ``max_outside`` metres beyond the field: one UAV that flew off would
    otherwise shrink every panel (the rest of its path is cut at the frame). A wide field stacks the
    panels in one column (``cols`` overrides); each axes is about ``px_per_m`` pixels a metre.
    """
    return save_figure(trajectory_panels_figure(panels, cols, px_per_m, max_outside), path)


def _finite(values: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    v = np.asarray(values, dtype=float)
    ok = np.isfinite(v)
    return np.where(ok, v, 0.0), ok


def bar_chart_figure(categories: Sequence[str], metrics: Mapping[str, tuple[Sequence[float], Sequence[float]]],
                     title: str = "", cols: Optional[int] = None, xlabel: str = "", dpi: float = 100) -> "Figure":
    """The Figure :func:`bar_chart` writes.

    One axes per metric: the y axis is labelled with the metric label (its unit in it), the x axis
    names the categories (and says ``xlabel`` when given). A non-finite mean draws no bar and reads "n/a".
    """
    if not metrics:
        raise ValueError("no metrics to chart")
    from matplotlib import colormaps

    categories = [str(c) for c in categories]
    n = len(metrics)
    cols = cols or min(n, 3)
    rows = -(-n // cols)
    rotate = len(categories) > 4 or max((len(c) for c in categories), default=0) > 8
    panel_w = max(3.8, 0.6 * len(categories) + 1.6)
    fig = new_figure((cols * panel_w, rows * (3.0 + (0.4 if rotate else 0.0)) + (0.4 if title else 0.0)), dpi=dpi)
    axes = fig.subplots(rows, cols, squeeze=False)
    palette = colormaps["tab10"]
    colours = [palette(k % 10) for k in range(len(categories))]
    x = np.arange(len(categories))
    for k, ax in enumerate(axes.flat):
        if k >= n:
            ax.set_visible(False)
            continue
        label, (means, stds) = list(metrics.items())[k]
        m, ok = _finite(means)
        s, _ = _finite(stds)
        s = np.where(ok, np.abs(s), 0.0)
        ax.bar(x, m, width=0.6, color=colours, edgecolor="k", linewidth=0.5, zorder=2)
        ax.errorbar(x[ok], m[ok], yerr=s[ok], fmt="none", ecolor="k", elinewidth=1.0, capsize=4, zorder=3,
                    label="mean ± 1 std")
        for xi, mi, si, good in zip(x, m, s, ok):
            up = mi >= 0  # the value sits beyond the whisker's end
            ax.annotate(f"{mi:.3g}" if good else "n/a", (xi, mi + si if up else mi - si), xytext=(0, 3 if up else -3),
                        textcoords="offset points", ha="center", va="bottom" if up else "top", fontsize=8)
        ax.axhline(0.0, color="k", lw=0.8, zorder=2)
        ax.margins(y=0.18)
        ax.set_xticks(x, categories, rotation=30 if rotate else 0, ha="right" if rotate else "center")
        ax.set_ylabel(label)
        if xlabel:
            ax.set_xlabel(xlabel)
        ax.grid(True, axis="y", lw=0.4, alpha=0.5, zorder=0)
        if k == 0 and ok.any():
            ax.legend(loc="best", fontsize=8, frameon=False)
    if title:
        fig.suptitle(title, fontsize=11)
    return fig


def bar_chart(path: str | Path, categories: Sequence[str], metrics: Mapping[str, tuple[Sequence[float], Sequence[float]]],
              title: str = "", cols: Optional[int] = None, xlabel: str = "") -> Path:
    """One panel per ``metric label -> (means, stds)`` over ``categories``, ``cols`` a row; PNG with ``title``."""
    return save_figure(bar_chart_figure(categories, metrics, title, cols, xlabel), path)
