"""Training curves as PNGs with matplotlib (labelled axes, ticks), shared by the training scripts."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence


def line_plot(x: Sequence[float], y: Sequence[float], title: str, out_png: Path, marks: Sequence[float] = (),
              xlabel: str = "", ylabel: str = ""):
    """``y`` against ``x``; ``marks`` draws vertical lines at those x (e.g. DAgger round boundaries). Returns the figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.2, 4.2))
    for v in marks:
        ax.axvline(v, color="0.8", lw=1)
    ax.plot(list(x), list(y), lw=1.8)
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return fig
