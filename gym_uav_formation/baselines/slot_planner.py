"""A privileged slot-tracking planner: IAPF without its obstacle field (the campaign's DAgger teacher).

Each UAV aims at its formation slot one decision ahead (estimated target plus template, with the
target's estimated velocity as feed-forward), keeps IAPF's neighbour repulsion and escape rule, and
leaves obstacle avoidance wholly to :class:`~gym_uav_formation.baselines.common.PrimitiveMapper`'s
clearance cost: among all 15 primitives and their refinements it keeps the one whose reference
lands closest to the slot while staying ``obstacle_margin`` from the cylinders (read from the map)
for the next second. With no repulsion pushing the goal off the slot, the swarm passes cylinders
as close as that margin allows, which on the validation seeds tracked better than every IAPF gain
tried (``policies/pretrained/campaign/README.md``).

It is not one of the paper's baselines: it reads the obstacle map, so it serves as a privileged
teacher and upper reference, never as a deployed controller.
"""

from __future__ import annotations

from typing import Optional

from gym_uav_formation.baselines.iapf import IAPFController


class SlotPlannerController(IAPFController):
    """:class:`IAPFController` with ``repulsion = 0``: the slot goal, the mapper's clearance cost.

    Args: as :class:`IAPFController`, less ``repulsion`` and ``influence`` (no obstacle field).
    """

    name = "slot-planner"

    def __init__(self, attraction: float = 1.2, neighbour_gain: float = 2.0, safe_distance: float = 1.2,
                 max_speed: float = 3.5, stuck_speed: float = 0.3, stuck_distance: float = 1.0,
                 escape_speed: float = 1.5, obstacle_margin: Optional[float] = 0.4,
                 neighbour_margin: Optional[float] = 0.5, primitives: str = "all") -> None:
        super().__init__(attraction=attraction, repulsion=0.0, neighbour_gain=neighbour_gain,
                         safe_distance=safe_distance, max_speed=max_speed, stuck_speed=stuck_speed,
                         stuck_distance=stuck_distance, escape_speed=escape_speed, obstacle_margin=obstacle_margin,
                         neighbour_margin=neighbour_margin, primitives=primitives)
