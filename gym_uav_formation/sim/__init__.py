"""Physics world: PyBullet client, Crazyflie model, cylinder obstacles and flight control."""

from gym_uav_formation.sim.crazyflie import GRAVITY, CrazyflieParams, load_crazyflie
from gym_uav_formation.sim.obstacles import DENSITY_PRESETS, CylinderField, FieldConfig, generate_field
from gym_uav_formation.sim.control import ControlGains, SwarmController
from gym_uav_formation.sim.world import Contact, FlightLog, Reference, SwarmState, World

__all__ = ["World", "FlightLog", "Reference", "SwarmState", "Contact", "ControlGains", "SwarmController", "GRAVITY", "CrazyflieParams", "load_crazyflie", "DENSITY_PRESETS", "CylinderField", "FieldConfig", "generate_field"]
