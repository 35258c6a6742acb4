"""gym_uav_formation: multi-UAV formation control and target tracking in cluttered 3D space."""

__version__ = "0.1.0"

from gym_uav_formation.sim import CylinderField

__all__ = ["__version__", "CylinderField"]
