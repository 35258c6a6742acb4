"""A slot-tracking planner whose obstacle avoidance reads only each UAV's own voxel map.

It is :mod:`~gym_uav_formation.baselines.slot_planner` (IAPF without its obstacle field: every UAV
aims at its formation slot one decision ahead) with the map-based clearance cost replaced by one
computed from the UAV's observation, the depth channel of ``obs["voxels"]``. Each candidate
reference of :class:`~gym_uav_formation.baselines.common.PrimitiveMapper` is sampled over
``check_horizon`` seconds, moved into the UAV's heading frame and scored with the shield's
:func:`~gym_uav_formation.shield.point_clearance` against the depth map eroded by
``obstacle_margin``. Three choices make that work (paper-high, validation seeds 100-129,
``policies/pretrained/campaign/README.md``):

- **a two-second look-ahead that coasts** (``check_horizon=2``, the mapper's ``coast``): the
  mapper's segments are short and end within a decision; held at their endpoints they look safe
  even when the UAV will fly on into a cylinder. Without coasting 30 % of the UAVs were lost.
- **behind the sensor plane is blocked** (``behind``): the window sees only ahead of the UAV, and
  a point more than ``behind`` metres behind its plane is unknown. The shield counts the unknown as
  free; here it counts as occupied, so a UAV does not turn back into a cylinder it has just passed
  and no longer sees. That took the alive rate from 95 % to 100 %.
- **the window's far face is open** (``open_far_face``, as :class:`~gym_uav_formation.action_mask.MaskConfig`).

The target comes from the same Kalman filter as the policy's observation, the neighbours' positions
and velocities are those of ``obs["nodes"]``, and the formation template is the task's. Unlike the
paper's IAPF and VRB baselines and the slot planner, it never reads the obstacle map. It still
plans from the UAV's true state (position, velocity and acceleration), as every baseline here does.

:class:`LocalPlannerController` (``local-planner``) goes one step further: its formation goal is
made of what the observation carries (the swarm's centroid from ``nodes``, the Laplacian gradient
of ``self[9:12]``), so no UAV needs to know which slot of the template is its own.
"""

from __future__ import annotations

from typing import Any, Optional, Sequence

import numpy as np

from gym_uav_formation.baselines.common import PrimitiveMapper, check_velocity_scales, target_ahead
from gym_uav_formation.baselines.fields import clip_norm, neighbour_repulsion
from gym_uav_formation.baselines.slot_planner import SlotPlannerController
from gym_uav_formation.planning import heading_rotation
from gym_uav_formation.shield import eroded_depth, point_clearance


def _check_sensor_args(margin: float, behind: Optional[float]) -> None:
    if not (np.isfinite(margin) and margin >= 0):
        raise ValueError(f"the sensor margin must be finite and >= 0 m, got {margin!r}")
    if behind is not None and not (np.isfinite(behind) and behind >= 0):
        raise ValueError(f"behind must be None or finite and >= 0 m, got {behind!r}")


class SensorMapper(PrimitiveMapper):
    """:class:`PrimitiveMapper` whose obstacle term reads the UAVs' voxel maps (set :attr:`voxels` before each call).

    Args:
        env: the env whose planner and sensor are used.
        sensor_margin: clearance kept from what the depth map shows [m].
        behind: points more than this far behind the sensor plane [m] count as blocked; ``None``:
            as free (the shield's rule).
        open_far_face: see :func:`~gym_uav_formation.shield.eroded_depth`.
        **kwargs: :class:`PrimitiveMapper`'s (``obstacle_margin`` is the map's and stays ``None``).
    """

    def __init__(self, env, sensor_margin: float = 0.4, behind: Optional[float] = 0.3, open_far_face: bool = True,
                 **kwargs: Any) -> None:
        if kwargs.get("obstacle_margin") is not None:
            raise TypeError("SensorMapper reads no map: obstacle_margin must be None (use sensor_margin)")
        super().__init__(env, **kwargs)
        _check_sensor_args(sensor_margin, behind)
        self.sensor_margin, self.behind, self.open_far_face = float(sensor_margin), behind, bool(open_far_face)
        self.sensor = env.sensor_config
        self.voxels: Optional[np.ndarray] = None

    @property
    def checks_clearance(self) -> bool:
        return True

    def _obstacle_overlap(self, times: np.ndarray, pts: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """(N, C) squared worst violation of ``sensor_margin`` by world points (T, N, C, 3) in each UAV's own map,
        times the number of samples T.

        The worst sample, not the sum over samples as the map's cost: a segment that grazes a
        cylinder once pays as much as one that stays in it (on the validation seeds the summed cost
        lost a UAV that this one did not).
        """
        if self.voxels is None:
            raise RuntimeError("set SensorMapper.voxels (N, 3, nz, ny) before planning")
        t, n, c, _ = pts.shape
        heading = np.broadcast_to(self.env.headings()[None, :, None], (t, n, c))
        rel = heading_rotation((pts - pos[None, :, None]).reshape(-1, 3), -heading.reshape(-1)).reshape(t, n, c, 3)
        rel = rel.transpose(1, 2, 0, 3)  # (N, C, T, 3): heading frame, the sensor's
        depth = eroded_depth(self.voxels[:, 0], self.sensor, self.sensor_margin, self.open_far_face)
        clear = point_clearance(rel, depth, self.sensor)  # (N, C, T); +inf outside the window
        if self.behind is not None:
            clear = np.minimum(clear, rel[..., 0] + self.behind)
        blind = ~self.voxels.reshape(n, -1).any(axis=1)  # no map (a dead UAV, sensing off): nothing to check
        clear[blind] = np.inf
        return t * np.maximum(-clear.min(axis=-1), 0.0) ** 2


class SensorPlannerController(SlotPlannerController):
    """The slot planner with the obstacle cost of its own sensing (module docstring).

    Args:
        obstacle_margin: clearance kept from what each UAV's depth map shows [m].
        check_horizon: look-ahead of the clearance test [s].
        behind: see :class:`SensorMapper`.
        open_far_face: see :class:`SensorMapper`.
        velocity_scales: the terminal velocities tried, as multiples of the goal velocity
            (:class:`PrimitiveMapper`); a 0 adds candidates that stop.
        centre_candidates: also try each primitive along its own direction (:class:`PrimitiveMapper`).
        **kwargs: the other keywords of :class:`SlotPlannerController` (so of IAPF, less ``repulsion``
            and ``influence``).

    The defaults of the last two are every teacher's before the twelfth session. With
    ``velocity_scales=(1.0, 0.5, 0.0)`` and ``centre_candidates=True``, the local planner lost
    none of 1500 validation UAVs (paper-medium 200-299, paper-high 200-349, full physics), where the
    defaults lost 4 of 1200 (paper-high 200-299), and its search is three times larger
    (``policies/pretrained/campaign/README.md``).
    """

    name = "sensor-planner"

    def __init__(self, obstacle_margin: float = 0.4, check_horizon: float = 2.0, behind: Optional[float] = 0.3,
                 open_far_face: bool = True, velocity_scales: Sequence[float] = (1.0, 0.5),
                 centre_candidates: bool = False, **kwargs: Any) -> None:
        super().__init__(obstacle_margin=None, **kwargs)  # the map's margin: this planner reads no map
        if not (np.isfinite(check_horizon) and check_horizon > 0):
            raise ValueError(f"check_horizon must be > 0 s, got {check_horizon!r}")
        _check_sensor_args(obstacle_margin, behind)
        check_velocity_scales(velocity_scales)
        self.sensor_kwargs = dict(sensor_margin=obstacle_margin, behind=behind, open_far_face=open_far_face)
        self.search_kwargs = dict(velocity_scales=tuple(float(v) for v in velocity_scales),
                                  centre_candidates=bool(centre_candidates))
        self.check_horizon = float(check_horizon)

    def _make_mapper(self) -> SensorMapper:
        if self.env.sensor is None:
            raise ValueError(f"{type(self).__name__} needs the voxel sensor (sensing is None in this env)")
        return SensorMapper(self.env, neighbour_margin=self.neighbour_margin, primitives=self.primitives,
                            check_horizon=self.check_horizon, coast=True, **self.sensor_kwargs, **self.search_kwargs)

    def _prepare(self, observations: dict) -> None:
        super()._prepare(observations)
        env = self.env
        voxels = np.zeros((env.num_uavs,) + env.sensor_config.image_shape, dtype=np.float32)
        for agent, obs in observations.items():
            voxels[env.agent_index[agent]] = obs["voxels"]
        self.mapper.voxels = voxels


def scale_velocity(pos: np.ndarray, live: np.ndarray, template: np.ndarray, gain: float) -> np.ndarray:
    """(N, 3) radial velocity [m/s] that scales the live swarm about its centroid toward the template's size.

    ``gain * (R_template / R - 1) * (p_i - centroid)`` for live UAVs (zero for the others), with
    ``R`` the RMS distance of the live UAVs from their centroid and ``R_template`` that of the live
    UAVs' template slots from theirs. It is a pure scaling: it moves no centroid and changes no
    shape, so it leaves the Laplacian formation error and the centroid term alone. Zero with fewer
    than two live UAVs, or while they coincide.
    """
    out = np.zeros_like(pos, dtype=np.float64)
    if live.sum() < 2:
        return out
    rel = pos[live] - pos[live].mean(axis=0)
    radius = _rms_radius(rel)
    if radius < 1e-6:
        return out
    out[live] = gain * (_rms_radius(template[live] - template[live].mean(axis=0)) / radius - 1.0) * rel
    return out


def tether_velocity(pos: np.ndarray, live: np.ndarray, target: np.ndarray, radius: float, gain: float) -> np.ndarray:
    """(N, 3) velocity [m/s] toward ``target`` for live UAVs farther from it than ``radius`` [m].

    ``gain * (d_i - radius) * (target - p_i) / d_i`` where ``d_i = ||target - p_i|| > radius``, zero
    inside the radius and for dead UAVs: a UAV at its slot feels nothing, one that has strayed is
    pulled back in proportion to how far beyond the radius it is.
    """
    out = np.zeros_like(pos, dtype=np.float64)
    rel = np.asarray(target, dtype=np.float64)[None, :] - pos
    dist = np.linalg.norm(rel, axis=1)
    far = live & (dist > radius)
    out[far] = gain * ((dist[far] - radius) / dist[far])[:, None] * rel[far]
    return out


def _rms_radius(rel: np.ndarray) -> float:
    """RMS norm of the rows of ``rel`` (positions about their centroid)."""
    return float(np.sqrt(np.mean(np.sum(rel * rel, axis=1))))


class LocalPlannerController(SensorPlannerController):
    """The sensor planner with a formation goal made only of what each UAV observes: no slot identity.

    The slot planners aim every UAV at ``target + template[i]``, which fixes the formation's rotation
    and each UAV's place in it: neither is in the observation. Here each UAV's velocity is the
    estimated target velocity, plus ``attraction`` times the live swarm centroid's offset from the
    estimated target (the centroid is the mean of the ``nodes`` positions), minus ``shape_gain``
    times the gradient of the Laplacian formation error (``obs["self"][9:12]``), plus IAPF's
    neighbour repulsion. That error is invariant to rotating, translating and scaling the swarm, so
    any rotation of the formation is as good as another, and the repulsion keeps the spacing from
    collapsing. Obstacles come from the UAV's own voxel map, as in :class:`SensorPlannerController`.

    Nothing in those terms holds the formation's size: the swarm's spacing drifts (the nearest UAV
    2.7-3.3 m away on the test seeds, against the template's 2 m) and a student's drifts further.
    ``scale_gain`` adds :func:`scale_velocity`, a radial velocity about the live centroid that brings
    the swarm's RMS radius back to the template's. The template's size is a constant of the task and
    the radius is computable from ``nodes`` (every live UAV's relative position), so this term, too,
    needs no slot identity.

    Nor does anything hold one UAV near the others: the Laplacian gradient of a UAV 10 m out is
    about 0.01 1/m, so a UAV that climbs around a cylinder and overshoots flies on at the target's
    velocity and leaves the field (the strays of the campaign's eighteenth session).
    ``tether_gain`` adds :func:`tether_velocity`, a pull toward the estimated target for a UAV
    farther from it than the template's largest slot radius plus ``tether_margin``. The UAV's offset
    from the estimated target is ``obs["self"][3:6]``, so this term needs no slot identity either.

    Args:
        shape_gain: gain on the formation-error gradient [m^2/s] (the gradient is in 1/m).
        scale_gain: gain of the size term [1/s]; 0 (the default, and every teacher before the ninth
            session) leaves the size free.
        tether_gain: gain of the tether [1/s]; 0 (the default, and every teacher before the
            eighteenth session) leaves a stray UAV free.
        tether_margin: slack of the tether beyond the template's largest slot radius [m].
        **kwargs: the keywords of :class:`SensorPlannerController`.
    """

    name = "local-planner"

    def __init__(self, shape_gain: float = 20.0, scale_gain: float = 0.0, tether_gain: float = 0.0,
                 tether_margin: float = 2.0, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        for name, v in (("shape_gain", shape_gain), ("scale_gain", scale_gain), ("tether_gain", tether_gain),
                        ("tether_margin", tether_margin)):
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        self.shape_gain, self.scale_gain = float(shape_gain), float(scale_gain)
        self.tether_gain, self.tether_margin = float(tether_gain), float(tether_margin)

    def command(self) -> tuple[np.ndarray, np.ndarray]:
        """World-frame goal positions and velocities (N, 3) one decision ahead."""
        env = self.env
        s, dt, live = env.world.state, env.decision_period, env.alive
        target, est_v, template = target_ahead(env)
        grad = env.formation_gradient()
        centroid = s.pos[live].mean(axis=0) if live.any() else target
        vel = est_v + self.attraction * (target - centroid - est_v * dt) - self.shape_gain * grad
        if self.scale_gain > 0:
            vel = vel + scale_velocity(s.pos, live, template, self.scale_gain)
        if self.tether_gain > 0:
            radius = float(np.linalg.norm(template - template.mean(axis=0), axis=1).max()) + self.tether_margin
            vel = vel + tether_velocity(s.pos, live, target, radius, self.tether_gain)
        vel = vel + neighbour_repulsion(s.pos, live, self.safe_distance, self.neighbour_gain)
        vel = clip_norm(vel, self.max_speed)
        return s.pos + vel * dt, vel

