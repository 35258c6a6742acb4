"""Sensor geometry: the window ahead of each UAV, its voxel grid and the heading frame.

Frames. Each UAV senses in its *heading frame*: x forward along the heading, y to the left,
z up. It is gravity aligned (yaw only, no roll or pitch), so a banking UAV does not tilt its map.
The heading is the direction of the horizontal velocity while the horizontal speed is above
``heading_speed_threshold`` (0.3 m/s by default), and the body yaw below it (hover).

Window. Forward x in [0, depth], lateral y in [-width/2, width/2], vertical z in
[-height/2, height/2] around the UAV; voxels of ``resolution`` metres. The paper's window is
5 m x 10 m x 5 m at 0.1 m: 50 x 100 x 50 voxels.

Image layout. The sensor returns ``(3, nz, ny)`` float32 images: row 0 is the top of the window
(highest z) and column 0 its left edge (+y), as the UAV sees the scene looking forward.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

BACKENDS = ("analytic", "pybullet")


def _cells(extent: float, resolution: float, name: str) -> int:
    if not np.isfinite(extent) or extent <= 0:
        raise ValueError(f"sensor {name} must be positive and finite, got {extent}")
    n = extent / resolution
    if abs(n - round(n)) > 1e-6 * max(1.0, n):
        raise ValueError(f"resolution {resolution} m does not divide the sensor {name} {extent} m")
    return int(round(n))


@dataclass(frozen=True)
class SensorConfig:
    """Window extents and resolution in metres; defaults are the paper's (Sec. IV.B)."""

    depth: float = 5.0  # forward extent (x)
    width: float = 10.0  # lateral extent (y)
    height: float = 5.0  # vertical extent (z)
    resolution: float = 0.1
    max_range: Optional[float] = None  # forward reach of the rays; None = the window depth
    heading_speed_threshold: float = 0.3  # m/s; below it the body yaw sets the heading
    backend: str = "analytic"

    def __post_init__(self) -> None:
        if not np.isfinite(self.resolution) or self.resolution <= 0:
            raise ValueError(f"sensor resolution must be positive and finite, got {self.resolution}")
        for name in ("depth", "width", "height"):
            _cells(getattr(self, name), self.resolution, name)
        if self.max_range is not None and not (np.isfinite(self.max_range) and self.max_range > 0):
            raise ValueError(f"sensor max_range must be positive, got {self.max_range}")
        if self.heading_speed_threshold < 0:
            raise ValueError("heading_speed_threshold must be >= 0")
        if self.backend not in BACKENDS:
            raise ValueError(f"sensor backend must be one of {BACKENDS}, got {self.backend!r}")

    @property
    def nx(self) -> int:
        return _cells(self.depth, self.resolution, "depth")

    @property
    def ny(self) -> int:
        return _cells(self.width, self.resolution, "width")

    @property
    def nz(self) -> int:
        return _cells(self.height, self.resolution, "height")

    @property
    def image_shape(self) -> tuple[int, int, int]:
        return (3, self.nz, self.ny)

    @property
    def reach(self) -> float:
        """Forward distance the rays cover (m)."""
        return self.depth if self.max_range is None else min(self.depth, self.max_range)

    @property
    def lateral_offsets(self) -> np.ndarray:
        """(ny,) column centres in y (m), column 0 = left edge (+y)."""
        return self.width / 2 - (np.arange(self.ny) + 0.5) * self.resolution

    @property
    def vertical_offsets(self) -> np.ndarray:
        """(nz,) row centres in z relative to the UAV (m), row 0 = top."""
        return self.height / 2 - (np.arange(self.nz) + 0.5) * self.resolution


def sensor_heading(velocity: np.ndarray, yaw: np.ndarray, speed_threshold: float = 0.3) -> np.ndarray:
    """(N,) heading angles (rad): horizontal velocity direction, or ``yaw`` when slower than the threshold."""
    v = np.asarray(velocity, dtype=np.float64)
    speed = np.hypot(v[:, 0], v[:, 1])
    return np.where(speed > speed_threshold, np.arctan2(v[:, 1], v[:, 0]), np.asarray(yaw, dtype=np.float64))


def heading_axes(heading: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit forward and left vectors (N, 3) of the gravity-aligned heading frame."""
    c, s = np.cos(heading), np.sin(heading)
    z = np.zeros_like(c)
    return np.stack([c, s, z], -1), np.stack([-s, c, z], -1)
