"""Non-learned controllers behind the controller protocol (:mod:`gym_uav_formation.controllers`).

Pure numpy (no torch). :mod:`.reference` holds the naive references (random, fly-at-target);
:mod:`.iapf`, :mod:`.vrb` and :mod:`.leader` the classical formation baselines of the paper's
Table I, :mod:`.slot_planner` the privileged teacher of the DAgger stage, and :mod:`.sensor_planner`
the same teacher avoiding obstacles from each UAV's own voxel map. All of them share
:class:`~gym_uav_formation.baselines.common.PrimitiveMapper` to fly through the same action space
as the learned policy.
"""

from gym_uav_formation.baselines.common import PrimitiveMapper
from gym_uav_formation.baselines.iapf import IAPFController
from gym_uav_formation.baselines.leader import LeaderFollowerController
from gym_uav_formation.baselines.reference import FlyAtTargetController, RandomController
from gym_uav_formation.baselines.slot_planner import SlotPlannerController
from gym_uav_formation.baselines.sensor_planner import LocalPlannerController, SensorMapper, SensorPlannerController
from gym_uav_formation.baselines.vrb import VRBController

__all__ = ["RandomController", "FlyAtTargetController", "IAPFController", "VRBController", "LeaderFollowerController",
           "SlotPlannerController", "SensorPlannerController", "LocalPlannerController", "PrimitiveMapper",
           "SensorMapper"]
