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

from typing import Any

from gym_uav_formation.baselines.iapf import IAPFController


class SlotPlannerController(IAPFController):
    """:class:`IAPFController` with ``repulsion = 0``: the slot goal, the mapper's clearance cost.

    Args: the keywords of :class:`IAPFController`, with its defaults, less ``repulsion`` and
    ``influence`` (there is no obstacle field to tune).
    """

    name = "slot-planner"

    def __init__(self, **kwargs: Any) -> None:
        fixed = sorted({"repulsion", "influence"} & set(kwargs))
        if fixed:
            raise TypeError(f"{type(self).__name__} has no obstacle field: it takes no {', '.join(fixed)}")
        super().__init__(repulsion=0.0, **kwargs)
