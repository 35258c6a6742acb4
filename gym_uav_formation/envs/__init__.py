"""Registered environments: PettingZoo ParallelEnv and Gymnasium views of FormationTracking-v0."""

from gym_uav_formation.envs.formation_tracking import FormationTrackingEnv
from gym_uav_formation.envs.gym_env import FormationTrackingGymEnv
from gym_uav_formation.envs.scenarios import SCENARIOS
from gym_uav_formation.envs.wrappers import FlatActionWrapper

ENV_ID = "gym_uav_formation/FormationTracking-v0"

__all__ = ["FormationTrackingEnv", "FormationTrackingGymEnv", "FlatActionWrapper", "SCENARIOS", "ENV_ID"]
