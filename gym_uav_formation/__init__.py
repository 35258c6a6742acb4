"""gym_uav_formation: multi-UAV formation control and target tracking in cluttered 3D space.

Importing the package registers ``gym_uav_formation/FormationTracking-v0`` with Gymnasium and
PettingZoo (Gymnasium 1.x dropped entry-point plugin discovery, so registration happens here).
"""

__version__ = "0.1.0"

import gymnasium
import pettingzoo

from gym_uav_formation.sim import CylinderField, World

ENV_ID = "gym_uav_formation/FormationTracking-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="gym_uav_formation.envs.gym_env:FormationTrackingGymEnv")
if ENV_ID not in pettingzoo.parallel_registry:
    pettingzoo.register("parallel", ENV_ID, entry_point="gym_uav_formation.envs.formation_tracking:FormationTrackingEnv")
    pettingzoo.register("aec", ENV_ID, entry_point="gym_uav_formation.formation_tracking_v0:raw_env")

__all__ = ["__version__", "CylinderField", "World", "ENV_ID"]
