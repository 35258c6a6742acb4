"""Physics world: PyBullet client, Crazyflie model, cylinder obstacles and flight control."""

from gym_uav_formation.sim.crazyflie import GRAVITY, CrazyflieParams, load_crazyflie
from gym_uav_formation.sim.obstacles import DENSITY_PRESETS, CylinderField, FieldConfig, generate_field

__all__ = ["GRAVITY", "CrazyflieParams", "load_crazyflie", "DENSITY_PRESETS", "CylinderField", "FieldConfig", "generate_field"]
