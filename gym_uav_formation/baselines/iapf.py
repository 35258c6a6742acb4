"""IAPF: an improved artificial potential field for formation tracking (paper's Table I baseline).

Each UAV's velocity command is the estimated target velocity plus an attraction to its formation
slot, a Khatib repulsion from cylinders with Ge and Cui's goal-distance factor, and a linear
repulsion from neighbours closer than ``safe_distance``. A UAV that is stuck (small command, slot
still far: a local minimum of the field) adds a tangential component around the nearest obstacle,
always turning the same way, which is the usual escape rule. The command is mapped to the
env's primitives by :class:`~gym_uav_formation.baselines.common.PrimitiveMapper`.

References: O. Khatib, "Real-time obstacle avoidance for manipulators and mobile robots", IJRR
1986; S. S. Ge and Y. J. Cui, "New potential functions for mobile robot path planning", IEEE
T-RA 2000. Like every baseline here it reads the obstacle map and formation template from the
env (privileged information the learned policy does not get) and the target from the same
Kalman filter as the policy.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from gym_uav_formation.baselines.common import ActionDict, PrimitiveMapper, actions_for, require_env, target_ahead
from gym_uav_formation.baselines.fields import clip_norm, cylinder_offsets, neighbour_repulsion, obstacle_repulsion


class IAPFController:
    """Improved artificial potential field (see the module doc). All gains are keywords.

    Args:
        attraction: slot attraction gain [1/s].
        repulsion: obstacle repulsion gain [m^3/s].
        influence: obstacle influence distance rho0 [m] (surface gap).
        neighbour_gain: neighbour repulsion at contact [m/s].
        safe_distance: neighbour repulsion range [m].
        max_speed: command speed limit [m/s].
        stuck_speed: below this command speed, with the slot farther than ``stuck_distance``, escape.
        stuck_distance: [m].
        escape_speed: tangential escape speed [m/s].
        obstacle_margin, neighbour_margin: clearances [m] the primitive choice keeps from cylinders and
            UAVs (see :class:`PrimitiveMapper`); ``None`` turns that check off.
        primitives: which primitives the mapper searches (``"all"``, ``"neighbours"``, ``"nearest"``).
    """

    name = "iapf"

    def __init__(self, attraction: float = 1.2, repulsion: float = 1.5, influence: float = 2.0,
                 neighbour_gain: float = 2.0, safe_distance: float = 1.2, max_speed: float = 3.5,
                 stuck_speed: float = 0.3, stuck_distance: float = 1.0, escape_speed: float = 1.5,
                 obstacle_margin: Optional[float] = 0.4, neighbour_margin: Optional[float] = 0.5,
                 primitives: str = "all") -> None:
        self.primitives = primitives
        self.attraction, self.repulsion, self.influence = attraction, repulsion, influence
        self.neighbour_gain, self.safe_distance, self.max_speed = neighbour_gain, safe_distance, max_speed
        self.stuck_speed, self.stuck_distance, self.escape_speed = stuck_speed, stuck_distance, escape_speed
        self.obstacle_margin, self.neighbour_margin = obstacle_margin, neighbour_margin
        self.env = None

    def reset(self, env_info: Optional[dict] = None) -> None:
        self.env = require_env(env_info, "IAPFController")
        self.mapper = self._make_mapper()

    def _make_mapper(self) -> PrimitiveMapper:
        """The map from goals to actions, built at reset with the env (subclasses change the clearance cost)."""
        return PrimitiveMapper(self.env, obstacle_margin=self.obstacle_margin,
                               neighbour_margin=self.neighbour_margin, primitives=self.primitives)

    def command(self) -> tuple[np.ndarray, np.ndarray]:
        """World-frame goal positions and velocities (N, 3) one decision ahead."""
        env = self.env
        pos, dt = env.world.state.pos, env.decision_period
        target, est_v, template = target_ahead(env)
        to_slot = target + template - pos
        dist = np.linalg.norm(to_slot, axis=1)
        field = env.world.obstacles.data
        # attraction to the slot as it is now: flying est_v already follows the slot's motion, and
        # pulling towards the slot one decision ahead on top of it would settle a decision ahead
        vel = est_v + self.attraction * (to_slot - est_v * dt)
        vel = vel + obstacle_repulsion(pos, field, self.influence, self.repulsion, goal_distance=dist)
        vel = vel + neighbour_repulsion(pos, env.alive, self.safe_distance, self.neighbour_gain)
        stuck = (np.linalg.norm(vel - est_v, axis=1) < self.stuck_speed) & (dist > self.stuck_distance)
        if stuck.any() and len(field):
            gap, normal = cylinder_offsets(pos[stuck], field)
            nearest = normal[np.arange(stuck.sum()), np.argmin(gap, axis=1)]
            vel[stuck] += self.escape_speed * np.stack([-nearest[:, 1], nearest[:, 0], np.zeros(len(nearest))], 1)
        vel = clip_norm(vel, self.max_speed)
        return pos + vel * dt, vel

    def act(self, observations: dict) -> ActionDict:
        self._prepare(observations)
        index, refine = self.mapper(*self.command())
        return actions_for(list(observations), self.env, index, refine)

    def primitive_labels(self, observations: dict) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Per agent of ``observations``: every primitive's best refinement (K, 9) and its cost (K,).

        The same search as :meth:`act`, which flies the primitive of least cost
        (:meth:`PrimitiveMapper.per_primitive`); imitation learning uses the others as soft labels.
        """
        self._prepare(observations)
        refine, cost = self.mapper.per_primitive(*self.command())
        idx = self.env.agent_index
        return {a: (refine[idx[a]], cost[idx[a]]) for a in observations}

    def _prepare(self, observations: dict) -> None:
        """Before a search: check the controller is reset (subclasses also read the observations)."""
        if self.env is None:
            raise RuntimeError("call reset(env_info) before act()")
