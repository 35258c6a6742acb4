"""Ray-cast voxel sensing: each UAV's 3-channel map of the window ahead (paper Sec. IV.B)."""

from gym_uav_formation.sensing.columns import ColumnHits, to_channels
from gym_uav_formation.sensing.config import BACKENDS, SensorConfig, heading_axes, sensor_heading
from gym_uav_formation.sensing.sensor import VoxelSensor

__all__ = ["VoxelSensor", "SensorConfig", "ColumnHits", "to_channels", "sensor_heading", "heading_axes", "BACKENDS"]
