"""Position-based leader-follower: the naive reference of the comparison.

UAV 0 (the lowest live index) is the leader and flies to its own slot around the estimated
target. Every follower flies to the leader's position plus its template offset from the leader,
one decision ahead at the leader's velocity. Nothing avoids obstacles or neighbours: the primitive
is the one nearest the goal (``PrimitiveMapper`` without clearance checks).

Reference: J. P. Desai, J. Ostrowski and V. Kumar, "Controlling formations of multiple mobile
robots", ICRA 1998 (the position-based, l-l variant).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from gym_uav_formation.baselines.common import ActionDict, PrimitiveMapper, actions_for, require_env, target_ahead
from gym_uav_formation.baselines.fields import clip_norm


class LeaderFollowerController:
    """Leader to its slot, followers to fixed offsets from the leader (see the module doc).

    Args:
        gain: goal-tracking gain [1/s].
        max_speed: command speed limit [m/s].
    """

    name = "leader"

    def __init__(self, gain: float = 1.5, max_speed: float = 3.5) -> None:
        self.gain, self.max_speed = gain, max_speed
        self.env = None

    def reset(self, env_info: Optional[dict] = None) -> None:
        self.env = require_env(env_info, "LeaderFollowerController")
        self.mapper = PrimitiveMapper(self.env)

    def command(self) -> tuple[np.ndarray, np.ndarray]:
        env = self.env
        s, dt = env.world.state, env.decision_period
        target, est_v, template = target_ahead(env)
        leader = int(np.flatnonzero(env.alive)[0]) if env.alive.any() else 0
        leader_goal = target + template[leader]
        goal_vel = np.empty_like(s.pos)
        goal_vel[:] = s.vel[leader]
        goal = s.pos[leader] + s.vel[leader] * dt + (template - template[leader])
        goal[leader] = leader_goal
        goal_vel[leader] = est_v
        # the goals are a decision ahead: the gain acts on what flying goal_vel for dt leaves over
        vel = clip_norm(goal_vel + self.gain * (goal - s.pos - goal_vel * dt), self.max_speed)
        return s.pos + vel * dt, vel

    def act(self, observations: dict) -> ActionDict:
        if self.env is None:
            raise RuntimeError("call reset(env_info) before act()")
        index, refine = self.mapper(*self.command())
        return actions_for(list(observations), self.env, index, refine)
