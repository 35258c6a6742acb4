"""The voxel sensor: one interface over the analytic and PyBullet backends."""

from __future__ import annotations

from typing import Optional

import numpy as np

from gym_uav_formation.sensing.analytic import analytic_columns
from gym_uav_formation.sensing.columns import ColumnHits, ground_rows, to_channels
from gym_uav_formation.sensing.config import SensorConfig, sensor_heading
from gym_uav_formation.sensing.pybullet_rays import pybullet_columns
from gym_uav_formation.sim.obstacles import CylinderField
from gym_uav_formation.sim.rotations import yaw_of


class VoxelSensor:
    """Ray-cast voxel sensing of the window ahead of each UAV (paper Sec. IV.B).

    ``scan(world)`` returns ``(N, 3, nz, ny)`` float32 images in [0, 1] (default (N, 3, 50, 100)):
    nearest-obstacle depth, occupancy thickness and known-cell fraction; see
    :mod:`gym_uav_formation.sensing.columns` for the exact definitions and
    :mod:`gym_uav_formation.sensing.config` for frames and layout.

    Args:
        config: window, resolution, range, heading rule and backend (``"analytic"``: exact
            numpy intersection with the world's cylinder field, the fast default;
            ``"pybullet"``: ``rayTestBatch`` against any static bodies in the world).
    """

    def __init__(self, config: SensorConfig = SensorConfig()) -> None:
        self.config = config

    @property
    def image_shape(self) -> tuple[int, int, int]:
        return self.config.image_shape

    def headings(self, world) -> np.ndarray:
        """(N,) sensing headings of the world's UAVs (velocity direction, or yaw at hover)."""
        s = world.state
        return sensor_heading(s.vel, yaw_of(s.rotation), self.config.heading_speed_threshold)

    def scan(self, world, headings: Optional[np.ndarray] = None) -> np.ndarray:
        """Sense from the world's current UAV positions (and ``headings``, default :meth:`headings`)."""
        heading = self.headings(world) if headings is None else headings
        return self.scan_at(world.state.pos, heading, field=world.obstacles, client=world.client_id)

    def scan_at(self, positions: np.ndarray, headings: np.ndarray, *, field: Optional[CylinderField] = None,
                client: Optional[int] = None) -> np.ndarray:
        """Sense from arbitrary poses: positions (N, 3) m, headings (N,) rad.

        The analytic backend needs ``field``; the PyBullet backend needs ``client`` (a world's
        ``client_id``).
        """
        pos = np.asarray(positions, dtype=np.float64)
        heading = np.asarray(headings, dtype=np.float64)
        if pos.ndim != 2 or pos.shape[1] != 3:
            raise ValueError(f"positions must have shape (N, 3), got {pos.shape}")
        if heading.shape != (pos.shape[0],):
            raise ValueError(f"headings must have shape ({pos.shape[0]},), got {heading.shape}")
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(heading))):
            raise ValueError("positions and headings must be finite")
        return to_channels(self.columns(pos, heading, field=field, client=client), ground_rows(pos, self.config), self.config)

    def columns(self, positions: np.ndarray, headings: np.ndarray, *, field=None, client=None) -> ColumnHits:
        """The raw per-column ray results behind :meth:`scan_at`."""
        if self.config.backend == "analytic":
            if field is None:
                raise ValueError("the analytic backend needs the obstacle field")
            return analytic_columns(field, positions, headings, self.config)
        if client is None:
            raise ValueError("the pybullet backend needs a PyBullet client (world.client_id)")
        return pybullet_columns(client, positions, headings, self.config, skip=ground_rows(positions, self.config))
