"""Shared pieces of the classical baselines: the map from a desired motion to the env's action.

Every baseline computes, per UAV, a *goal*: where it wants to be one decision from now and with
which velocity (world frame). :class:`PrimitiveMapper` turns that into the policy's action space
(a primitive index and its 9-number refinement) by search: for each UAV it plans candidate
refinements of all 15 primitives with the env's own planner (angles pointed at the goal, segment
lengths that are multiples of the distance to the goal, terminal velocity = the goal velocity or a
fraction of it) and keeps the one whose reference after ``decision_period`` lands closest to the
goal. Under the env's mean-speed timing rule a segment that ends *at* the goal with the goal
velocity takes about one decision when the UAV already flies at that speed, so the search can hit
the goal instead of falling short of it. So every method flies through the same planner,
physics and controller as the learned policy, and none gets a finer action than it has.
"""

from __future__ import annotations

from typing import Any, Optional, Sequence

import numpy as np

from gym_uav_formation.distance import signed_distance
from gym_uav_formation.planning import PrimitiveLibrary, RefinementBounds, heading_rotation, plan_primitives
from gym_uav_formation.planning.feasibility import resolve_limits

ActionDict = dict[str, dict[str, Any]]


def target_ahead(env) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The estimated target one decision ahead (3,), its velocity (3,) and the formation template then (N, 3).

    The slots every baseline aims for are ``target + template``.
    """
    dt = env.decision_period
    vel = np.asarray(env.estimator.velocity, dtype=float)
    return np.asarray(env.estimator.position, dtype=float) + vel * dt, vel, env.schedule.template_at(env.time + dt)


class PrimitiveMapper:
    """Nearest primitive-plus-refinement to a desired (position, velocity) one decision ahead.

    Args:
        env: the :class:`~gym_uav_formation.envs.FormationTrackingEnv` whose planner is used.
        goal_distance_ratios: segment lengths tried per primitive, as multiples of the distance to
            the goal (clipped into the refinement's distance range).
        distance_levels: further refinement values ``u0`` of the planning distance (absolute lengths).
        velocity_scales: multiples of the goal velocity tried as terminal velocity.
        velocity_weight: weight [s^2] of the velocity miss against the position miss (m^2).
        obstacle_margin: if set [m], candidates whose reference passes within this clearance of a
            cylinder (or of the ground) during the next ``check_horizon`` seconds pay
            ``safety_weight * sum(overlap^2)``; ``None`` maps motion only (a naive method).
        neighbour_margin: the same against the other UAVs, extrapolated at constant velocity.
        safety_weight: weight of those overlaps [1/m^2 per m^2].
        check_horizon: how far along each candidate the clearance is checked [s].
        primitives: ``"nearest"`` searches the refinements of the primitive whose cell holds the goal
            direction, plus its neighbour cells (``"neighbours"``), or of all of them (``"all"``).
        coast: in the clearance check, a candidate that ends within ``check_horizon`` continues at its
            terminal velocity instead of holding its endpoint (off for the paper's baselines, whose
            Table I rows were measured without it).
        centre_candidates: also try every candidate of a primitive with zero angle offsets (along the
            primitive's own direction), not only aimed at the goal. Why: where the goal lies behind a
            cylinder, every goal-aimed candidate flies toward it, and the local planner was lost there
            (paper-high, validation seeds 200-299, ``policies/pretrained/campaign/README.md``). Off by
            default (every teacher and baseline before the twelfth session).
    """

    def __init__(self, env, goal_distance_ratios: Sequence[float] = (1.0, 2.0, 4.0, 8.0),
                 distance_levels: Sequence[float] = (), velocity_scales: Sequence[float] = (1.0, 0.5),
                 velocity_weight: float = 0.1,
                 obstacle_margin: Optional[float] = None, neighbour_margin: Optional[float] = None,
                 safety_weight: float = 100.0, check_horizon: float = 1.0, primitives: str = "all",
                 coast: bool = False, centre_candidates: bool = False) -> None:
        if primitives not in ("all", "nearest", "neighbours"):
            raise ValueError(f"primitives must be 'all', 'nearest' or 'neighbours', got {primitives!r}")
        check_velocity_scales(velocity_scales)
        self.primitives = primitives
        self.env = env
        self.library: PrimitiveLibrary = env.library
        self.limits = resolve_limits(env.world.params)
        self.bounds: RefinementBounds = env.refinement_bounds
        self.goal_distance_ratios = np.asarray(goal_distance_ratios, dtype=float)
        self.distance_levels = np.asarray(distance_levels, dtype=float)
        if self.goal_distance_ratios.size + self.distance_levels.size == 0:
            raise ValueError("give at least one goal distance ratio or distance level")
        self.velocity_scales = np.asarray(velocity_scales, dtype=float)
        self.velocity_weight = float(velocity_weight)
        self.obstacle_margin, self.neighbour_margin = obstacle_margin, neighbour_margin
        self.safety_weight, self.check_horizon = float(safety_weight), float(check_horizon)
        self.coast = bool(coast)
        self.centre_candidates = bool(centre_candidates)
        elev, azim = self.library.angles(np.arange(self.library.n_primitives))
        self._elev, self._azim = elev, azim

    def candidates(self, direction_h: np.ndarray, goal_vel_h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Candidate (index (N, C), refine (N, C, 9)) aimed along heading-frame ``direction_h`` (N, 3)."""
        n = len(direction_h)
        k = self.library.n_primitives
        az = np.arctan2(direction_h[:, 1], direction_h[:, 0])
        el = np.arctan2(direction_h[:, 2], np.linalg.norm(direction_h[:, :2], axis=1))
        u_az = np.clip((az[:, None] - self._azim[None]) / max(self.bounds.delta_phi, 1e-9), -1, 1)  # (N, K)
        u_el = np.clip((el[:, None] - self._elev[None]) / max(self.bounds.delta_theta, 1e-9), -1, 1)
        goal_dist = np.linalg.norm(direction_h, axis=1)
        u_d = np.clip((self.goal_distance_ratios[None] * goal_dist[:, None] - self.library.radius)
                      / max(self.bounds.delta_d, 1e-9), -1, 1)  # (N, R)
        u_d = np.concatenate([u_d, np.broadcast_to(self.distance_levels, (n, len(self.distance_levels)))], axis=1)
        nd, nv, na = u_d.shape[1], len(self.velocity_scales), 2 if self.centre_candidates else 1
        refine = np.zeros((n, k, na, nd, nv, 9))  # primitive-major: per_primitive reshapes (n, k, -1)
        refine[..., 0] = u_d[:, None, None, :, None]
        refine[:, :, 0, ..., 1] = u_el[:, :, None, None]  # angle variant 0 aims at the goal, 1 (if any) keeps 0
        refine[:, :, 0, ..., 2] = u_az[:, :, None, None]
        vel = goal_vel_h[:, None, None, None, :] * self.velocity_scales[None, None, None, :, None] / self.bounds.max_speed
        norm = np.linalg.norm(vel, axis=-1, keepdims=True)
        refine[..., 3:6] = (vel / np.maximum(norm, 1.0))[:, :, None]
        refine = refine.reshape(n, k, na * nd, nv, 9)
        index = np.broadcast_to(np.arange(k)[None, :, None, None], (n, k, na * nd, nv))
        if self.primitives != "all":
            # angular miss of each cell: how far the offsets had to be clipped
            miss = np.abs((az[:, None] - self._azim[None]) / max(self.bounds.delta_phi, 1e-9) - u_az) \
                + np.abs((el[:, None] - self._elev[None]) / max(self.bounds.delta_theta, 1e-9) - u_el) \
                + 1e-3 * (np.abs(u_az) + np.abs(u_el))
            width = 1 if self.primitives == "nearest" else 3
            keep = np.argsort(miss, axis=1, kind="stable")[:, :width]  # (N, width)
            rows = np.arange(n)[:, None]
            return (index[rows, keep].reshape(n, -1), refine[rows, keep].reshape(n, -1, 9))
        return index.reshape(n, -1), refine.reshape(n, -1, 9)

    def __call__(self, goal_pos: np.ndarray, goal_vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Actions (index (N,), refine (N, 9)) of all UAVs for world-frame goals (N, 3) one decision ahead."""
        index, refine, cost = self.scored(goal_pos, goal_vel)
        best = np.argmin(cost, axis=1)
        rows = np.arange(len(index))
        return index[rows, best].astype(np.int64), refine[rows, best].astype(np.float32)

    def per_primitive(self, goal_pos: np.ndarray, goal_vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each primitive's best candidate: refinements (N, K, 9) and their costs (N, K).

        The primitive of least cost with its refinement is what :meth:`__call__` returns (ties go to
        the lower index in both). Imitation learning uses the rest as soft labels: which primitives
        are nearly as good, and how each would be refined. Needs ``primitives="all"``.
        """
        if self.primitives != "all":
            raise ValueError(f"per_primitive needs primitives='all', not {self.primitives!r}")
        index, refine, cost = self.scored(goal_pos, goal_vel)
        n, k = len(index), self.library.n_primitives
        cost = cost.reshape(n, k, -1)  # candidates are primitive-major (see candidates)
        best = np.argmin(cost, axis=2)
        rows, cols = np.arange(n)[:, None], np.arange(k)[None]
        return (refine.reshape(n, k, -1, 9)[rows, cols, best].astype(np.float32),
                cost[rows, cols, best].astype(np.float32))

    def scored(self, goal_pos: np.ndarray, goal_vel: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every candidate and its cost: index (N, C), refine (N, C, 9), cost (N, C)."""
        env = self.env
        s = env.world.state
        n = env.num_uavs
        goal_pos, goal_vel = np.asarray(goal_pos, float), np.asarray(goal_vel, float)
        if goal_pos.shape != (n, 3) or goal_vel.shape != (n, 3):
            raise ValueError(f"goals must have shape ({n}, 3), got {goal_pos.shape} and {goal_vel.shape}")
        if not (np.isfinite(goal_pos).all() and np.isfinite(goal_vel).all()):
            raise ValueError("goal positions or velocities contain NaN or inf")
        heading = env.headings()
        # world -> heading frame is the inverse yaw rotation
        direction = heading_rotation(goal_pos - s.pos, -heading)
        index, refine = self.candidates(direction, heading_rotation(goal_vel, -heading))
        c = index.shape[1]
        rep = lambda x: np.repeat(x, c, axis=0)  # noqa: E731
        traj = plan_primitives(rep(s.pos), rep(s.vel), rep(env.last_acceleration), index.reshape(-1),
                               refine.reshape(-1, 9), rep(heading), self.limits, **env.planner_kwargs)
        dt = env.decision_period
        p = traj.evaluate(dt, order=0).reshape(n, c, 3)
        v = traj.evaluate(dt, order=1).reshape(n, c, 3)
        cost = np.sum((p - goal_pos[:, None]) ** 2, -1) + self.velocity_weight * np.sum((v - goal_vel[:, None]) ** 2, -1)
        if self.checks_clearance:
            cost = cost + self.safety_weight * self._overlap(traj, s.pos, s.vel, n, c)
        return index, refine, cost

    @property
    def checks_clearance(self) -> bool:
        """Whether candidates pay for clearance violations (any margin set)."""
        return self.obstacle_margin is not None or self.neighbour_margin is not None

    def _check_points(self, traj, n: int, c: int) -> tuple[np.ndarray, np.ndarray]:
        """Sample times (T,) over ``check_horizon`` and each candidate's reference there (T, N, C, 3).

        With ``coast`` a candidate that ends before a sample continues at its terminal velocity (the
        UAV does not stop there; the next decision starts from that velocity); otherwise it holds
        its endpoint, which makes short segments look safe beyond their end.
        """
        times = np.linspace(self.check_horizon / 8, self.check_horizon, 8)
        pts = traj.evaluate(times, order=0)  # (T, N*C, 3)
        if self.coast:
            past = np.maximum(times[:, None] - traj.durations[None], 0.0)  # (T, N*C)
            pts = pts + past[..., None] * traj.evaluate(np.max(traj.durations), order=1)[None]  # held: v(T_i)
        return times, pts.reshape(len(times), n, c, 3)

    def _overlap(self, traj, pos: np.ndarray, vel: np.ndarray, n: int, c: int) -> np.ndarray:
        """Summed squared clearance violations (N, C) along each candidate's next ``check_horizon`` s."""
        times, pts = self._check_points(traj, n, c)
        out = self._obstacle_overlap(times, pts, pos)
        if self.neighbour_margin is not None and n > 1:
            m = self.neighbour_margin
            others = pos[None] + times[:, None, None] * vel[None]  # (T, N, 3) constant-velocity guess
            gap = np.linalg.norm(pts[:, :, :, None, :] - others[:, None, None, :, :], axis=-1)  # (T, N, C, N)
            alive = self.env.alive
            gap[:, np.arange(n), :, np.arange(n)] = np.inf
            gap[..., ~alive] = np.inf
            out += (np.maximum(m - gap, 0.0) ** 2).sum(axis=(0, 3))
        return out

    def _obstacle_overlap(self, times: np.ndarray, pts: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """(N, C) summed squared violations of ``obstacle_margin`` by the points (T, N, C, 3): the map's cylinders and ground."""
        m = self.obstacle_margin
        if m is None:
            return np.zeros(pts.shape[1:3])
        d = signed_distance(pts.reshape(-1, 3), self.env.world.obstacles, ground=True, cull=m).reshape(pts.shape[:-1])
        return (np.maximum(m - d, 0.0) ** 2).sum(axis=0)


def check_velocity_scales(scales: Sequence[float]) -> None:
    """``ValueError`` unless ``scales`` (multiples of the goal velocity tried as terminal velocity) is a
    non-empty sequence of finite numbers."""
    try:
        arr = np.asarray(scales, dtype=float)
    except (TypeError, ValueError):  # ragged or not numbers: numpy's own message would not name the argument
        arr = None
    if arr is None or arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ValueError(f"velocity_scales must be a non-empty sequence of finite numbers, got {scales!r}")


def actions_for(agents: Sequence[str], env, index: np.ndarray, refine: np.ndarray) -> ActionDict:
    """The action dict of ``agents`` from per-UAV arrays indexed like ``env.possible_agents``."""
    return {a: {"primitive": int(index[env.agent_index[a]]), "refine": refine[env.agent_index[a]].copy()} for a in agents}


def require_env(env_info: Optional[dict], name: str):
    """The env from ``reset(env_info)``: the classical baselines read its map and formation template."""
    if not env_info or "env" not in env_info:
        raise ValueError(f"{name} needs reset(env_info) with env_info['env'] = the FormationTrackingEnv "
                         "(it uses the obstacle map and the formation template)")
    return env_info["env"]
