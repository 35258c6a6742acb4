"""VRB: a virtual rigid body (virtual structure) carried by the target (paper's Table I baseline).

The formation template is a rigid body whose origin follows the estimated target with its
velocity; each UAV's goal is its slot on that body, one decision ahead. Obstacles deform the
body locally: a slot that falls within ``clearance`` of a cylinder is pushed radially out to that
clearance, and a UAV whose straight path to its slot cuts an inflated cylinder steers for the
tangent side of it. Neighbour spacing is left to the rigid geometry. The goal is mapped to the
env's primitives by :class:`~gym_uav_formation.baselines.common.PrimitiveMapper` with its
clearance check.

Reference: M. A. Lewis and K.-H. Tan, "High precision formation control of mobile robots using
virtual structures", Autonomous Robots 1997; R. W. Beard et al., "A coordination architecture for
spacecraft formation control", IEEE T-CST 2001. It reads the obstacle map and the template from
the env (privileged) and the target from the shared Kalman filter.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from gym_uav_formation.baselines.common import ActionDict, PrimitiveMapper, actions_for, require_env, target_ahead
from gym_uav_formation.baselines.fields import clip_norm, cylinder_offsets


class VRBController:
    """Virtual rigid body with obstacle-deformed slots (see the module doc).

    Args:
        gain: slot-tracking gain [1/s] added to the body velocity.
        clearance: slot and path clearance from cylinder surfaces [m].
        max_speed: command speed limit [m/s].
        obstacle_margin, neighbour_margin: clearances of the primitive choice (``PrimitiveMapper``).
        primitives: which primitives the mapper searches (``"all"``, ``"neighbours"``, ``"nearest"``).
    """

    name = "vrb"

    def __init__(self, gain: float = 1.5, clearance: float = 0.8, max_speed: float = 3.5,
                 obstacle_margin: Optional[float] = 0.4, neighbour_margin: Optional[float] = 0.5,
                 primitives: str = "all") -> None:
        self.primitives = primitives
        self.gain, self.clearance, self.max_speed = gain, clearance, max_speed
        self.obstacle_margin, self.neighbour_margin = obstacle_margin, neighbour_margin
        self.env = None

    def reset(self, env_info: Optional[dict] = None) -> None:
        self.env = require_env(env_info, "VRBController")
        self.mapper = PrimitiveMapper(self.env, obstacle_margin=self.obstacle_margin,
                                      neighbour_margin=self.neighbour_margin, primitives=self.primitives)

    def slots(self) -> np.ndarray:
        """Slots (N, 3) on the body one decision ahead, pushed out of inflated cylinders."""
        env = self.env
        target, _, template = target_ahead(env)
        slots = target + template
        field = env.world.obstacles.data
        if len(field):
            gap, normal = cylinder_offsets(slots, field)
            inside = gap < self.clearance
            push = np.where(inside, self.clearance - gap, 0.0)
            slots = slots + np.einsum("nk,nkc->nc", push, normal)
        return slots

    def command(self) -> tuple[np.ndarray, np.ndarray]:
        env = self.env
        pos, dt = env.world.state.pos, env.decision_period
        slots = self.slots()
        field = env.world.obstacles.data
        goal = self._detour(pos, slots, field) if len(field) else slots
        est_v = np.asarray(env.estimator.velocity, dtype=float)
        # goal is a decision ahead: the gain acts on the offset left after flying est_v for dt
        vel = clip_norm(est_v + self.gain * (goal - pos - est_v * dt), self.max_speed)
        return pos + vel * dt, vel

    def _detour(self, pos: np.ndarray, slots: np.ndarray, field: np.ndarray) -> np.ndarray:
        """Steer for the tangent side of the first inflated cylinder that cuts the path to the slot."""
        seg = (slots - pos)[:, :2]
        length = np.linalg.norm(seg, axis=1)
        u = seg / np.maximum(length, 1e-9)[:, None]
        rel = field[None, :, :2] - pos[:, None, :2]  # (N, K, 2)
        along = np.einsum("nkc,nc->nk", rel, u)
        perp = rel[..., 0] * u[:, None, 1] - rel[..., 1] * u[:, None, 0]  # signed lateral offset
        radius = field[None, :, 2] + self.clearance
        above = pos[:, None, 2] > field[None, :, 3]
        cuts = (along > 0) & (along < length[:, None] + radius) & (np.abs(perp) < radius) & ~above
        goal = slots.copy()
        for i in np.flatnonzero(cuts.any(axis=1)):
            k = np.flatnonzero(cuts[i])[np.argmin(along[i, cuts[i]])]
            side = 1.0 if perp[i, k] <= 0 else -1.0  # pass on the side away from the axis
            normal = np.array([-u[i, 1], u[i, 0]]) * side
            waypoint = field[k, :2] + normal * (radius[0, k] + 0.2)
            goal[i, :2] = waypoint
        return goal

    def act(self, observations: dict) -> ActionDict:
        if self.env is None:
            raise RuntimeError("call reset(env_info) before act()")
        index, refine = self.mapper(*self.command())
        return actions_for(list(observations), self.env, index, refine)
