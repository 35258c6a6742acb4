"""FormationTracking-v0: a UAV swarm tracks a moving target in formation through a cylinder field."""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, Optional, Sequence, Union

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from gym_uav_formation.action_mask import (MaskConfig, boxed_in, brake_where_boxed_in, mask_from_clearance,
                                            primitive_clearances)
from gym_uav_formation.distance import signed_distance
from gym_uav_formation.estimation import TargetEstimator
from gym_uav_formation.formation import FormationSchedule, conflict_intensity, formation_error_and_gradient, formation_error_percent
from gym_uav_formation.formation.size import check_guidance_size, size_error_and_gradient
from gym_uav_formation.metrics import EpisodeRecord, compute_metrics
from gym_uav_formation.planning import TIMINGS, PrimitiveLibrary, RefinementBounds, plan_primitives, resolve_limits
from gym_uav_formation.rewards import TERMS, RewardConfig, compute_reward, sample_times
from gym_uav_formation.sensing import SensorConfig, VoxelSensor, sensor_heading
from gym_uav_formation.envs.scenarios import scenario_kwargs
from gym_uav_formation.sim import World
from gym_uav_formation.sim.world import display_available
from gym_uav_formation.sim.obstacles import DENSITY_PRESETS, FieldConfig
from gym_uav_formation.sim.rotations import yaw_of
from gym_uav_formation.target import TargetMotion, make_target

NODE_DIM = 10  # p_ij (3), v_j (3), grad f_j (3), kappa_j (1)
SELF_BASE = 12  # v_i, p_i0, v_i0, grad f_i
STATE_PER_AGENT = 11  # p_j - target (3), v_j (3), grad f_j (3), kappa_j, alive
FormationSpec = Union[str, np.ndarray, Sequence]


CONTACT_KINDS = ("obstacle", "uav", "ground")
"""What a contact of :class:`~gym_uav_formation.sim.world.FlightLog` touched (its boolean fields); ``episode_metrics()["contact_ticks_<kind>"]`` counts each."""


def _rotate_to_heading(vectors: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """World vectors (N, ..., 3) into each agent's heading frame (x along heading, y left, z up)."""
    c, s = np.cos(heading), np.sin(heading)
    shape = (-1,) + (1,) * (vectors.ndim - 2)
    c, s = c.reshape(shape), s.reshape(shape)
    out = np.empty_like(vectors)
    out[..., 0] = c * vectors[..., 0] + s * vectors[..., 1]
    out[..., 1] = -s * vectors[..., 0] + c * vectors[..., 1]
    out[..., 2] = vectors[..., 2]
    return out


class FormationTrackingEnv(ParallelEnv):
    """PettingZoo ParallelEnv of the paper's task (Sec. IV): formation keeping while tracking a target.

    ## Description
    ``num_uavs`` Crazyflies (agents ``uav_0 ... uav_{N-1}``) fly among vertical cylinders and must
    keep a formation (graph-Laplacian metric) around a moving target that they observe through a
    constant-velocity Kalman filter. One step is one decision: every UAV picks a motion primitive
    and refines it; the resulting quintic reference is flown for ``decision_period`` seconds under
    the physics and controller of :class:`~gym_uav_formation.sim.World` (receding horizon: the next
    decision replans from the actual state).

    ## Action Space
    Per agent ``Dict(primitive=Discrete(15), refine=Box(-1, 1, (9,), float32))``: the primitive
    index (5 azimuths x 3 elevations, heading frame, index = m_phi * 3 + m_theta, 7 = straight
    ahead) and the refinement ``[dd, dtheta, dphi, v_T (3), a_T (3)]`` of
    :mod:`gym_uav_formation.planning`. Refinements outside [-1, 1] are **rejected** with a
    ``ValueError`` (the flat wrapper for stable-baselines3 clips them instead). The quintic of each
    decision lasts ``2 D / (|v0| + |v_T|)`` (``segment_timing="mean-speed"``), so the refined
    terminal velocity sets the speed: arriving at 1 m/s from 1 m/s flies 0.5 m per decision.

    ## Observation Space
    Per agent a ``Dict``; vectors are in the agent's *heading frame* (x along the sensing heading,
    y left, z up; the heading is the horizontal velocity direction above 0.3 m/s, else the yaw):

    - ``self`` (36,): ``[v_i, p_i0, v_i0, grad f_i, onehot(a^d_i(k-1)) (15), a^p_i(k-1) (9)]`` with
      ``p_i0`` = estimated target position minus the UAV's (m), ``v_i0`` = UAV velocity minus the
      estimated target velocity (m/s), ``grad f_i`` the Laplacian formation gradient (1/m; plus
      ``guidance_size_weight`` times the size error's gradient where that is set, see ``__init__``);
    - ``voxels`` (3, 50, 100): the ray-cast sensor map (depth, thickness, known), see
      :mod:`gym_uav_formation.sensing`; zeros when ``sensing=None``;
    - ``nodes`` (max_agents, 10): row 0 is the agent itself, then the other live UAVs in index
      order, each ``f_j = [p_ij, v_j, grad f_j, kappa_j]``; padded with zeros;
    - ``edges`` (max_agents,): the distances ``||p_j - p_i||`` (m) of those rows;
    - ``mask`` (max_agents,): 1 for a real row, 0 for padding;
    - ``primitive_mask`` (15,) int8 (with ``primitive_mask=True``, the default): 1 for the primitives
      whose nominal segment stays clear of the voxel map and the other UAVs over the next second,
      computed from the entries above alone (:mod:`gym_uav_formation.action_mask`); never all zero.
      It covers the ``primitive`` part of the action only, so it is not named ``action_mask``:
      PettingZoo's checkers pass an ``action_mask`` entry to ``action_space.sample(mask)``, which for
      this ``Dict`` action space expects one mask per part.

    ``state()`` (``state_space``) is the global state for centralized critics: per slot
    ``[p_j - p_target, v_j, grad f_j, kappa_j, alive]`` in the world frame (max_agents x 11), then
    the true target velocity (3) and the episode-time fraction (1).

    ## Rewards
    Eq. 8 per agent, ``r_i = 1.0 r_f + 1.5 r_t + 2.0 r_o,i + 0.1 r_s,i`` (plus ``lambda_z r_z``, the
    formation-size term that is not in the paper, with ``reward=RewardConfig(lambda_z=...)``; 0 by default) sampled every 0.1 s along
    the executed part of the planned quintic (``reward_sample="planned"``) or the flown states
    (``"flown"``): the formation error ``r_f`` and tracking ``r_t`` are team terms shared by every
    agent; the obstacle ``r_o`` and smoothness ``r_s`` terms are individual. Each UAV in contact with
    an obstacle or another UAV during the step also gets ``-collision_penalty``, and a UAV that is
    terminated pays ``crash_penalty`` for every decision left in the episode (all eq. 8 terms are
    costs, so without it ending early would pay). ``info[agent]
    ["reward_terms"]`` holds every weighted term; they sum to the reward.

    ## Starting State
    The target starts at ``(5, 0, 1.5)`` (sinusoid preset) inside the obstacle-free keep-out zone;
    the UAVs start at rest at their formation slots around it, jittered uniformly by
    ``start_jitter`` metres per horizontal axis, yaw 0. A new obstacle field is drawn on every
    reset for preset densities.

    ## Episode End
    - *Termination (per agent):* the UAV is on the ground (below ``min_altitude``), flipped (body z
      below the horizon), out of bounds (more than ``bounds_margin`` outside the field area, or above
      ``max_altitude``), or, with ``collision_terminates=True``, in contact with an obstacle or UAV.
      A terminated UAV is disarmed and leaves ``agents``; the others go on.
    - *Truncation (all agents):* the target reaches the end of its course, or ``max_steps`` steps.

    ## Arguments
    See ``__init__``: every tunable is a keyword with a default; ``scenario`` presets fill in the
    rest (:mod:`gym_uav_formation.envs.scenarios`) and any keyword overrides them.
    """

    # "human" (the PyBullet GUI) is offered only where a display exists, so checkers that build
    # the env in every listed mode work headless; asking for it without a display raises.
    metadata = {"name": "gym_uav_formation/FormationTracking-v0",
                "render_modes": ["rgb_array"] + (["human"] if display_available() else []), "render_fps": 2,  # one frame per decision, real time
                "is_parallelizable": True}

    def __init__(
        self,
        scenario: str = "paper-medium",
        *,
        num_uavs: Optional[int] = None,
        obstacles: Any = None,
        num_obstacles: Optional[int] = None,
        obstacle_density: Optional[str] = None,
        formation: Optional[FormationSpec] = None,
        formation_spacing: float = 2.0,
        guidance_size_weight: float = 0.0,
        guidance_size_scale: float = 1.0,
        target: Optional[Union[str, TargetMotion]] = None,
        target_kwargs: Optional[dict] = None,
        measurement_noise: float = 0.0,
        max_steps: int = 400,
        max_cycles: Optional[int] = None,
        decision_period: float = 0.5,
        segment_timing: str = "mean-speed",
        refinement_bounds: Optional[RefinementBounds] = None,
        dynamics: str = "pybullet",
        sensing: Optional[str] = "analytic",
        sensor: Optional[SensorConfig] = None,
        max_agents: Optional[int] = None,
        physics_hz: int = 240,
        ctrl_hz: int = 48,
        field_config: FieldConfig = FieldConfig(),
        reward: RewardConfig = RewardConfig(),
        reward_sample: str = "planned",
        collision_penalty: float = 10.0,
        crash_penalty: float = 50.0,
        collision_terminates: bool = False,
        primitive_mask: bool = True,
        mask_config: MaskConfig = MaskConfig(),
        start_jitter: float = 0.2,
        min_altitude: float = 0.1,
        max_altitude: float = 8.0,
        bounds_margin: float = 10.0,
        render_mode: Optional[str] = None,
        render_size: tuple[int, int] = (640, 480),
        camera: str = "chase",
    ) -> None:
        """
        Args:
            scenario: preset name (``paper-low|medium|high``, ``switching``, ``letters``, ``cross-scale``).
            num_uavs: number of UAVs (>= 1); default from the scenario.
            obstacles: obstacle spec for :class:`World` (preset name, count, rows, JSON path).
            num_obstacles: number of random cylinders (overrides the scenario's density).
            obstacle_density: ``"none" | "low" | "medium" | "high"`` (0/50/75/100 cylinders).
            formation: shape name (``make_shape``), ``"word:ICRA"``, an (N, 3) template, or a schedule
                ``[(t0, shape), (t1, shape), ...]`` switching at those times (s).
            formation_spacing: neighbour spacing of named shapes (m).
            guidance_size_weight: weight ``w`` of the size error in the observed guidance gradient:
                ``grad f_i + w dz/dp_i`` with ``z = log(R / R(O))^2``
                (:func:`~gym_uav_formation.formation.size.size_error_and_gradient`). 0 (default) is the paper's
                scale-invariant Laplacian gradient, which carries no size information.
            guidance_size_scale: the size that term asks for, as a multiple ``k`` of the template's RMS radius:
                ``z = log(R / (k R(O)))^2``. 1 is the template's own size.
            target: ``"sinusoid" | "waypoints" | "random"`` or a :class:`TargetMotion`.
            target_kwargs: keywords of the target model (e.g. ``amplitude``, ``period``).
            measurement_noise: std of the target position measurements (m); 0 = perfect.
            max_steps: truncation after this many decisions.
            max_cycles: PettingZoo's name for ``max_steps``; overrides it when given.
            decision_period: simulated seconds per step (default 0.5 s = 24 control ticks).
            segment_timing: the planner's duration rule for each primitive's quintic
                (:func:`gym_uav_formation.planning.nominal_duration`): ``"mean-speed"`` (the segment's
                mean speed is the mean of its boundary speeds, so the refined terminal velocity sets
                the speed) or ``"nominal"`` (the rule before 2026-12: every segment at about half
                the speed limit).
            refinement_bounds: physical ranges of the 9 refinement numbers
                (:class:`~gym_uav_formation.planning.RefinementBounds`); default
                ``RefinementBounds.from_params`` of the vehicle: ``d'`` in [0.5, 9.5] m, ``|v_T|`` up to
                the speed limit, angles half a grid cell, ``|a_T|`` up to half the acceleration limit.
            dynamics: ``"pybullet"`` (rotor physics) or ``"kinematic"`` (exact reference following).
            sensing: ``"analytic"``, ``"pybullet"`` or ``None`` (voxels are zeros).
            sensor: full sensor configuration (its ``backend`` is replaced by ``sensing``).
            max_agents: padding of the neighbour graph (>= num_uavs; default max(16, num_uavs)).
            physics_hz, ctrl_hz: simulator rates.
            field_config: obstacle generator parameters.
            reward: eq. 8 weights and sampling step.
            reward_sample: ``"planned"`` or ``"flown"``.
            collision_penalty: per-step penalty of a UAV in contact with an obstacle or UAV.
            crash_penalty: a terminated UAV pays this for every decision left in the episode.
            collision_terminates: whether such a contact terminates that UAV.
            primitive_mask: add the ``primitive_mask`` observation entry (see Observation Space).
            mask_config: the mask's look-ahead and margins (:class:`~gym_uav_formation.action_mask.MaskConfig`).
                With ``fallback_brake=True`` a UAV whose mask had no clear primitive flies the chosen primitive
                with :data:`~gym_uav_formation.action_mask.BRAKE_REFINEMENT` instead of its action's refinement
                (``info[agent]["braked"]``); it needs ``primitive_mask=True``.
            start_jitter: uniform start offset around each slot (m).
            min_altitude, max_altitude, bounds_margin: termination limits (m).
            render_mode: ``"rgb_array"`` (uint8 (H, W, 3)) or ``"human"`` (PyBullet GUI; needs a display).
            render_size: (width, height) of ``rgb_array`` frames.
            camera: ``"chase"``, ``"overview"`` or ``"field"``.
        """
        self._init_kwargs = {k: v for k, v in locals().items() if k not in ("self", "__class__")}
        preset = scenario_kwargs(scenario)
        num_uavs = preset["num_uavs"] if num_uavs is None else num_uavs
        if isinstance(num_uavs, bool) or not isinstance(num_uavs, (int, np.integer)) or num_uavs < 1:
            raise ValueError(f"num_uavs must be a positive integer, got {num_uavs!r}")
        self.num_uavs = int(num_uavs)
        if sum(x is not None for x in (obstacles, num_obstacles, obstacle_density)) > 1:
            raise ValueError("give at most one of obstacles, num_obstacles and obstacle_density")
        if num_obstacles is not None:
            if isinstance(num_obstacles, bool) or not isinstance(num_obstacles, (int, np.integer)) or num_obstacles < 0:
                raise ValueError(f"num_obstacles must be a non-negative integer, got {num_obstacles!r}")
            obstacles = int(num_obstacles)
        elif obstacle_density is not None:
            if obstacle_density not in DENSITY_PRESETS:
                raise ValueError(f"obstacle_density must be one of {sorted(DENSITY_PRESETS)}, got {obstacle_density!r}")
            obstacles = obstacle_density
        elif obstacles is None:
            obstacles = preset["obstacles"]
        for name, value in (("decision_period", decision_period), ("formation_spacing", formation_spacing)):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive, got {value}")
        self.guidance_size_weight, self.guidance_size_scale = check_guidance_size(guidance_size_weight, guidance_size_scale)
        if measurement_noise < 0 or start_jitter < 0 or collision_penalty < 0 or crash_penalty < 0:
            raise ValueError("measurement_noise, start_jitter, collision_penalty and crash_penalty must be >= 0")
        max_steps = max_steps if max_cycles is None else max_cycles
        if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
            raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
        ticks = decision_period * ctrl_hz
        if abs(ticks - round(ticks)) > 1e-9 or round(ticks) < 1:
            raise ValueError(f"decision_period={decision_period} s must be a whole number of control ticks (1/{ctrl_hz} s)")
        if sensing not in (None, "analytic", "pybullet"):
            raise ValueError(f"sensing must be 'analytic', 'pybullet' or None, got {sensing!r}")
        if segment_timing not in TIMINGS:
            raise ValueError(f"segment_timing must be one of {TIMINGS}, got {segment_timing!r}")
        if reward_sample not in ("planned", "flown"):
            raise ValueError(f"reward_sample must be 'planned' or 'flown', got {reward_sample!r}")
        if render_mode == "human" and not display_available():
            raise RuntimeError("render_mode='human' opens the PyBullet GUI and needs a display; use 'rgb_array' headless")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.max_agents = max(16, self.num_uavs, preset.get("max_agents", 0)) if max_agents is None else int(max_agents)
        if self.max_agents < self.num_uavs:
            raise ValueError(f"max_agents={self.max_agents} is smaller than num_uavs={self.num_uavs}")

        formation = preset["formation"] if formation is None else formation
        self.schedule = self._make_schedule(formation, formation_spacing)
        target = preset["target"] if target is None else target
        self.target = target if isinstance(target, TargetMotion) else make_target(target, **(target_kwargs or {}))
        self.decision_period = float(decision_period)
        self.ticks_per_step = int(round(ticks))
        self.max_steps = int(max_steps)
        self.dynamics = dynamics
        self.measurement_noise = float(measurement_noise)
        self.reward_config = RewardConfig(**{**reward.to_dict(), "sample": reward_sample})
        self.collision_penalty, self.collision_terminates = float(collision_penalty), bool(collision_terminates)
        self.crash_penalty = float(crash_penalty)
        self.start_jitter = float(start_jitter)
        if not isinstance(mask_config, MaskConfig):
            raise TypeError(f"mask_config must be a MaskConfig, got {type(mask_config).__name__}")
        self.use_primitive_mask, self.mask_config = bool(primitive_mask), mask_config
        if mask_config.fallback_brake and not self.use_primitive_mask:
            raise ValueError("mask_config.fallback_brake needs the mask: primitive_mask=True")
        self._boxed_in = np.zeros(self.num_uavs, dtype=bool)  # no clear primitive at the last observation
        self.min_altitude, self.max_altitude, self.bounds_margin = float(min_altitude), float(max_altitude), float(bounds_margin)
        self.library = PrimitiveLibrary()
        self.segment_timing = segment_timing
        if refinement_bounds is not None and not isinstance(refinement_bounds, RefinementBounds):
            raise TypeError(f"refinement_bounds must be a RefinementBounds, got {type(refinement_bounds).__name__}")
        self.render_mode, self.render_size, self.camera = render_mode, tuple(render_size), camera
        self.sensor = None
        sensor_cfg = sensor or SensorConfig()
        if sensing is not None:
            self.sensor = VoxelSensor(SensorConfig(**{**sensor_cfg.__dict__, "backend": sensing}))
        self._voxel_shape = sensor_cfg.image_shape
        self._sensor_config = sensor_cfg

        # keep the start area free for the whole formation around the target's start
        extent = max(float(np.linalg.norm(t[:, :2], axis=1).max()) for t in self.schedule.templates)
        field_config = dataclasses.replace(field_config, keepout_center=tuple(float(v) for v in self.target.start[:2]),
                                           keepout_radius=max(field_config.keepout_radius, extent + start_jitter + 1.5))
        self.world = World(self.num_uavs, obstacles=obstacles, field_config=field_config, physics_hz=physics_hz,
                           ctrl_hz=ctrl_hz, dynamics=dynamics, gui=(render_mode == "human"))
        self.refinement_bounds = refinement_bounds or RefinementBounds.from_params(
            library=self.library, limits=resolve_limits(self.world.params))
        self.possible_agents = [f"uav_{i}" for i in range(self.num_uavs)]
        self.agent_index = {a: i for i, a in enumerate(self.possible_agents)}
        self.agents: list[str] = []
        self._obs_space = self._build_observation_space()
        self._act_space = spaces.Dict({"primitive": spaces.Discrete(self.library.n_primitives),
                                       "refine": spaces.Box(-1.0, 1.0, (9,), np.float32)})
        self.state_space = spaces.Box(-np.inf, np.inf, (self.max_agents * STATE_PER_AGENT + 4,), np.float32)
        self._renderer = None
        self._needs_reset = True

    # ------------------------------------------------------------------ construction helpers
    def _make_schedule(self, formation: FormationSpec, spacing: float) -> FormationSchedule:
        if isinstance(formation, str):
            return FormationSchedule.from_names([(0.0, formation)], self.num_uavs, spacing=spacing)
        if isinstance(formation, (list, tuple)) and formation and isinstance(formation[0], (list, tuple)) \
                and len(formation[0]) == 2 and np.isscalar(formation[0][0]):
            return FormationSchedule.from_names(list(formation), self.num_uavs, spacing=spacing)
        template = np.asarray(formation, dtype=np.float64)
        if template.shape != (self.num_uavs, 3):
            raise ValueError(f"formation template must have shape ({self.num_uavs}, 3), got {template.shape}")
        return FormationSchedule([(0.0, template)])

    def _build_observation_space(self) -> spaces.Dict:
        self_dim = SELF_BASE + self.library.n_primitives + 9
        return spaces.Dict({
            "self": spaces.Box(-np.inf, np.inf, (self_dim,), np.float32),
            "voxels": spaces.Box(0.0, 1.0, self._voxel_shape, np.float32),
            "nodes": spaces.Box(-np.inf, np.inf, (self.max_agents, NODE_DIM), np.float32),
            "edges": spaces.Box(0.0, np.inf, (self.max_agents,), np.float32),
            "mask": spaces.Box(0.0, 1.0, (self.max_agents,), np.float32),
            **({"primitive_mask": spaces.Box(0, 1, (self.library.n_primitives,), np.int8)} if self.use_primitive_mask else {}),
        })

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent: str) -> spaces.Dict:
        self._check_agent(agent)
        return self._obs_space

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent: str) -> spaces.Dict:
        self._check_agent(agent)
        return self._act_space

    def _check_agent(self, agent: str) -> None:
        if agent not in self.agent_index:
            raise KeyError(f"unknown agent {agent!r}; agents are {self.possible_agents[0]} ... {self.possible_agents[-1]}")

    # ------------------------------------------------------------------ reset
    def reset(self, seed: Optional[int] = None, options: Optional[dict] = None):
        rng_seed = np.random.SeedSequence(seed) if seed is not None else None
        if rng_seed is not None or not hasattr(self, "_rng"):
            world_seq, self._rng_seq = (rng_seed or np.random.SeedSequence()).spawn(2)
            self._rng = np.random.default_rng(self._rng_seq)
            world_seed = int(world_seq.generate_state(1)[0])
        else:
            world_seed = None
        self.target.reset(self._rng)
        t_pos, t_vel, _ = self.target.state(0.0)
        template = self.schedule.template_at(0.0)
        jitter = self._rng.uniform(-self.start_jitter, self.start_jitter, (self.num_uavs, 3)) * [1.0, 1.0, 0.0]
        start = t_pos + template + jitter
        self.world.reset(world_seed, positions=start)
        self.estimator = TargetEstimator(self.decision_period, meas_std=self.measurement_noise)
        self.estimator.reset(t_pos, self._rng)
        self.agents = list(self.possible_agents)
        self.alive = np.ones(self.num_uavs, dtype=bool)
        self.steps = 0
        self.time = 0.0
        self.prev_action = np.zeros((self.num_uavs, self.library.n_primitives + 9), dtype=np.float32)
        self._acc = np.zeros((self.num_uavs, 3))
        self._truth = (t_pos, t_vel)
        self._record = {"times": [0.0], "positions": [start.copy()], "targets": [t_pos.copy()],
                        "contacts": [np.zeros(self.num_uavs, dtype=bool)], "templates": [template],
                        "velocities": [np.zeros((self.num_uavs, 3))]}
        self._contact_ticks = {k: 0 for k in CONTACT_KINDS}  # (tick, live UAV) pairs in contact, by what was touched
        self._needs_reset = False
        if self._renderer is not None:
            self._renderer.reset()
        obs = self._observations()
        return obs, {a: {"step_metrics": self._step_metrics(np.zeros(self.num_uavs, dtype=bool))} for a in self.agents}

    # ------------------------------------------------------------------ step
    def _parse_actions(self, actions: dict) -> tuple[np.ndarray, np.ndarray]:
        if not isinstance(actions, dict):
            raise TypeError(f"actions must be a dict keyed by agent, got {type(actions).__name__}")
        for agent in actions:
            if agent not in self.agent_index:
                raise KeyError(f"unknown agent {agent!r} in actions")
            if agent not in self.agents:
                raise ValueError(f"agent {agent!r} is terminated and cannot act")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise KeyError(f"missing actions for live agents {missing}")
        index = np.full(self.num_uavs, self.library.n_primitives // 2, dtype=np.int64)
        refine = np.zeros((self.num_uavs, 9))
        n_prim = self.library.n_primitives
        for agent in self.agents:
            act = actions[agent]
            if not isinstance(act, dict) or set(act) != {"primitive", "refine"}:
                raise ValueError(f"action of {agent} must be a dict with keys 'primitive' and 'refine'")
            prim = np.asarray(act["primitive"]).reshape(-1)
            whole = prim.size == 1 and (prim.dtype.kind in "iu" or (
                prim.dtype.kind == "f" and np.isfinite(prim).all() and float(prim[0]).is_integer()))
            if not whole:
                raise ValueError(f"primitive of {agent} must be one integer, got {act['primitive']!r}")
            k = int(prim[0])
            if not 0 <= k < n_prim:
                raise ValueError(f"primitive of {agent} must be in [0, {n_prim - 1}], got {k}")
            try:
                ref = np.asarray(act["refine"], dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"refine of {agent} must be 9 numbers, got {act['refine']!r}") from None
            if ref.shape != (9,):
                raise ValueError(f"refine of {agent} must have shape (9,), got {ref.shape}")
            if not np.all(np.isfinite(ref)):
                raise ValueError(f"refine of {agent} contains NaN or inf")
            if np.any(np.abs(ref) > 1.0 + 1e-6):
                raise ValueError(f"refine of {agent} must lie in [-1, 1], got max |value| {np.abs(ref).max():.3g}")
            i = self.agent_index[agent]
            index[i], refine[i] = k, np.clip(ref, -1.0, 1.0)
        return index, refine

    def step(self, actions: dict):
        if self._needs_reset:
            raise RuntimeError("call reset() before step(), and again after the episode has ended")
        index, refine = self._parse_actions(actions)
        braked = self._boxed_in & self.alive if self.mask_config.fallback_brake else np.zeros(self.num_uavs, dtype=bool)
        refine = brake_where_boxed_in(refine, braked)
        world, s = self.world, self.world.state
        heading = self._headings(s)
        traj = plan_primitives(s.pos, s.vel, self._acc, index, refine, heading, world.params, **self.planner_kwargs)

        t0 = self.time
        taus = np.arange(1, self.ticks_per_step + 1) * world.ctrl_dt
        log = world.fly(*(traj.evaluate(taus, order=o) for o in range(3)))
        live = self.alive[None]
        for kind in CONTACT_KINDS:
            self._contact_ticks[kind] += int((getattr(log, kind) & live).sum())
        contact_any = (log.any & live).any(axis=0)
        contact_hit = ((log.obstacle | log.uav) & live).any(axis=0)  # what the penalty counts
        rec = self._record
        rec["times"].extend(t0 + taus)
        rec["positions"].extend(log.pos)
        rec["velocities"].extend(log.vel)
        rec["targets"].extend(self.target.states(t0 + taus)[0])
        rec["contacts"].extend(log.any & live)
        rec["templates"].extend(self.schedule.template_at(t) for t in t0 + taus)
        self._acc = traj.evaluate(self.decision_period, order=2)
        self.steps += 1
        self.time = t0 + self.decision_period
        t_pos, t_vel, _ = self.target.state(self.time)
        self._truth = (t_pos, t_vel)
        self.estimator.update(t_pos)
        self.prev_action[:] = 0.0
        self.prev_action[np.arange(self.num_uavs), index] = 1.0
        self.prev_action[:, self.library.n_primitives:] = refine

        rewards, terms = self._rewards(traj, t0, contact_hit)
        state = world.state
        crashed = self._crashed(state) | (contact_hit if self.collision_terminates else False)
        newly_dead = crashed & self.alive
        truncate = self.steps >= self.max_steps or self.time >= self.target.duration - 1e-9
        # every step costs something (eq. 8 has no positive term), so a crash must cost more than
        # flying on: it pays crash_penalty for each decision left in the episode
        left = self.planned_steps - self.steps
        terms["crash"] = -self.crash_penalty * max(left, 0) * newly_dead.astype(float)
        rewards = rewards + terms["crash"]
        live = list(self.agents)
        terminations = {a: bool(newly_dead[self.agent_index[a]]) for a in live}
        truncations = {a: bool(truncate) for a in live}
        if newly_dead.any():
            world.disarm(newly_dead)
            self.alive &= ~newly_dead
        obs = self._observations(agents=live)
        step_metrics = self._step_metrics(contact_any)
        episode = self.episode_metrics() if (truncate or not self.alive.any()) else None
        infos = {}
        for a in live:
            i = self.agent_index[a]
            info = {"reward_terms": {k: float(v[i]) for k, v in terms.items()}, "step_metrics": dict(step_metrics),
                    "contact": bool(contact_any[i]), "collision": bool(contact_hit[i]), "crashed": bool(newly_dead[i]),
                    "braked": bool(braked[i])}
            if episode is not None:
                info["episode"] = dict(episode)
            infos[a] = info
        reward_dict = {a: float(rewards[self.agent_index[a]]) for a in live}
        self.agents = [a for a in live if not (terminations[a] or truncations[a])]
        if not self.agents:
            self._needs_reset = True
        return obs, reward_dict, terminations, truncations, infos

    # ------------------------------------------------------------------ pieces of a step
    @property
    def planned_steps(self) -> int:
        """Decisions in a full episode: to the end of the target's course, at most ``max_steps``."""
        if not np.isfinite(self.target.duration):  # an unbounded course: only max_steps ends it
            return self.max_steps
        return min(self.max_steps, int(np.ceil(self.target.duration / self.decision_period - 1e-9)))

    @property
    def planner_kwargs(self) -> dict:
        """Keywords of :func:`~gym_uav_formation.planning.plan_primitives` that reproduce this env's planning."""
        return {"library": self.library, "bounds": self.refinement_bounds, "timing": self.segment_timing}

    @property
    def sensor_config(self) -> SensorConfig:
        """The voxel window's configuration (extents, resolution): what ``obs["voxels"]`` is a picture of."""
        return self._sensor_config

    @property
    def mask_kwargs(self) -> dict:
        """Keywords of :func:`~gym_uav_formation.action_mask.primitive_mask` that reproduce this env's ``primitive_mask``."""
        return {"config": self.mask_config, "sensor": self._sensor_config, "params": self.world.params, **self.planner_kwargs}

    def headings(self) -> np.ndarray:
        """(N,) heading-frame yaw of every UAV [rad]: the frame of its observation and action."""
        return self._headings(self.world.state)

    @property
    def last_acceleration(self) -> np.ndarray:
        """(N, 3) reference acceleration at the end of the last step: the next plan starts from it."""
        return self._acc.copy()

    def _headings(self, s) -> np.ndarray:
        cfg = self.sensor.config if self.sensor is not None else SensorConfig()
        return sensor_heading(s.vel, yaw_of(s.rotation), cfg.heading_speed_threshold)

    def _rewards(self, traj, t0: float, contact_hit: np.ndarray):
        cfg = self.reward_config
        times = sample_times(self.decision_period, cfg.dt)
        target = self.target.states(t0 + times)[0]
        if cfg.sample == "planned":
            positions = traj.evaluate(times, order=0)
            snap = traj.evaluate(times, order=4)
        else:
            stride = max(1, int(round(cfg.dt * self.world.ctrl_hz)))
            flown = np.asarray(self._record["positions"][-(self.ticks_per_step + 1):])
            positions, snap = flown[::stride], None
            target = np.asarray(self._record["targets"][-(self.ticks_per_step + 1):])[::stride]
        template = self.schedule.template_at(t0)
        # dead UAVs leave the formation: score the live ones
        live = self.alive
        out = compute_reward(positions[:, live], target, None if snap is None else snap[:, live],
                             template[live] if live.sum() >= 2 else None, self.world.obstacles, cfg,
                             formation_errors=None if live.sum() >= 2 else np.zeros(len(positions)))
        terms = {}
        for key in TERMS:
            full = np.zeros(self.num_uavs)
            full[live] = out["weighted_" + key]
            terms[key] = full
        terms["collision"] = -self.collision_penalty * contact_hit.astype(float)
        total = sum(terms.values())
        return total, terms

    def _crashed(self, s) -> np.ndarray:
        xmin, ymin, xmax, ymax = self.world.field_config.area
        m = self.bounds_margin
        out = (s.pos[:, 0] < xmin - m) | (s.pos[:, 0] > xmax + m) | (s.pos[:, 1] < ymin - m) | (s.pos[:, 1] > ymax + m)
        out |= (s.pos[:, 2] < self.min_altitude) | (s.pos[:, 2] > self.max_altitude)
        out |= s.rotation[:, 2, 2] < 0.0  # flipped: body z below the horizon
        return out

    def formation_gradient(self) -> np.ndarray:
        """(N, 3) world-frame gradient [1/m] of the live swarm's Laplacian formation error (plus
        ``guidance_size_weight`` times the size error's, :mod:`~gym_uav_formation.formation.size`): the
        ``grad f_i`` of ``obs["self"][9:12]`` before its rotation into the heading frame (zero for dead
        UAVs, and for all while fewer than two are alive)."""
        grad = np.zeros((self.num_uavs, 3))
        live = self.alive
        if live.sum() >= 2:
            pos, tpl = self.world.state.pos[live], self.schedule.template_at(self.time)[live]
            _, g = formation_error_and_gradient(pos, tpl)
            if self.guidance_size_weight:
                g = g + self.guidance_size_weight * size_error_and_gradient(pos, self.guidance_size_scale * tpl)[1]
            grad[live] = g
        return grad

    def _graph(self, s, est_vel: np.ndarray):
        """Formation gradient (N, 3) and conflict intensity (N,) of the live swarm (``s`` is ``world.state``)."""
        grad = self.formation_gradient()
        kappa = conflict_intensity(s.vel - est_vel, grad)
        return grad, kappa

    def _observations(self, agents: Optional[list] = None) -> dict:
        agents = self.agents if agents is None else agents
        s = self.world.state
        est_pos, est_vel = self.estimator.position, self.estimator.velocity
        grad, kappa = self._graph(s, est_vel)
        heading = self._headings(s)
        n, m = self.num_uavs, self.max_agents
        own = np.concatenate([
            _rotate_to_heading(np.stack([s.vel, est_pos - s.pos, s.vel - est_vel, grad], axis=1), heading).reshape(n, -1),
            self.prev_action], axis=1).astype(np.float32)
        if self.sensor is not None:
            voxels = self.sensor.scan_at(s.pos, heading, field=self.world.obstacles, client=self.world.client_id)
        else:
            voxels = np.zeros((n,) + self._voxel_shape, dtype=np.float32)
        # neighbour graph: row 0 = self, then the other live UAVs in index order
        rel = s.pos[None, :, :] - s.pos[:, None, :]  # (i, j, 3) p_j - p_i
        feats = np.concatenate([rel, np.broadcast_to(s.vel[None], rel.shape), np.broadcast_to(grad[None], rel.shape)], axis=-1)
        feats = _rotate_to_heading(feats.reshape(n, n * 3, 3), heading).reshape(n, n, 9)
        dist = np.linalg.norm(rel, axis=-1)
        obs = {}
        live_idx = np.flatnonzero(self.alive)
        for agent in agents:
            i = self.agent_index[agent]
            order = [i] + [j for j in live_idx if j != i] if self.alive[i] else [i]
            k = len(order)
            nodes = np.zeros((m, NODE_DIM), dtype=np.float32)
            nodes[:k, :9] = feats[i, order]
            nodes[:k, 9] = kappa[order]
            edges = np.zeros(m, dtype=np.float32)
            edges[:k] = dist[i, order]
            mask = np.zeros(m, dtype=np.float32)
            mask[:k] = 1.0
            obs[agent] = {"self": own[i].copy(), "voxels": voxels[i], "nodes": nodes, "edges": edges, "mask": mask}
        if self.use_primitive_mask and obs:
            idx = [self.agent_index[a] for a in agents]
            clear = primitive_clearances(own[idx, :3], voxels[idx], np.stack([obs[a]["nodes"] for a in agents]),
                                         np.stack([obs[a]["mask"] for a in agents]), **self.mask_kwargs)
            masks = mask_from_clearance(clear, self.mask_config.fallback_tolerance)  # = action_mask.primitive_mask
            self._boxed_in[:] = False
            self._boxed_in[idx] = boxed_in(clear)
            for a, m_row in zip(agents, masks):
                obs[a]["primitive_mask"] = m_row
        return obs

    def state(self) -> np.ndarray:
        """Global state for centralized critics (see the class docstring), float32."""
        if not hasattr(self, "alive"):
            raise RuntimeError("call reset() before state()")
        s = self.world.state
        t_pos, t_vel = self._truth
        grad, kappa = self._graph(s, t_vel)
        per = np.zeros((self.max_agents, STATE_PER_AGENT))
        n = self.num_uavs
        per[:n, 0:3] = s.pos - t_pos
        per[:n, 3:6] = s.vel
        per[:n, 6:9] = grad
        per[:n, 9] = kappa
        per[:n, 10] = self.alive
        per[:n][~self.alive] = 0.0
        frac = self.time / self.target.duration if np.isfinite(self.target.duration) else self.steps / self.max_steps
        return np.concatenate([per.reshape(-1), t_vel, [frac]]).astype(np.float32)

    def _step_metrics(self, contact: np.ndarray) -> dict:
        s = self.world.state
        live = self.alive
        t_pos = self._truth[0]
        pos = s.pos[live] if live.any() else s.pos
        out = {"time": float(self.time), "tracking_error_m": float(np.linalg.norm(pos.mean(axis=0) - t_pos)),
               "collisions": int(contact.sum()), "alive": int(live.sum())}
        if live.sum() >= 2:
            out["formation_error_pct"] = float(formation_error_percent(pos, self.schedule.template_at(self.time)[live]))
            d = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.diag(np.full(len(pos), np.inf))
            out["min_uav_distance_m"] = float(d.min())
        if len(self.world.obstacles):
            # the episode metric's definition: cylinder ESDF, ground excluded
            out["min_obstacle_distance_m"] = float(signed_distance(pos, self.world.obstacles, ground=False).min())
        return out

    def episode_metrics(self) -> dict:
        """Metrics of the episode so far (:func:`gym_uav_formation.metrics.compute_metrics`), control rate."""
        r = self._record
        rec = EpisodeRecord(times=np.asarray(r["times"]), positions=np.asarray(r["positions"]),
                            target_positions=np.asarray(r["targets"]), contacts=np.asarray(r["contacts"]),
                            field=self.world.obstacles, template=np.asarray(r["templates"]),
                            velocities=np.asarray(r["velocities"]), alive=self.alive)
        out = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in compute_metrics(rec).items()}
        # how much of the course was flown, and by how many: low collision rates of swarms that
        # crash early are otherwise easy to misread
        out["completed_pct"] = 100.0 * self.steps / max(self.planned_steps, 1)
        out["alive_pct"] = 100.0 * float(self.alive.mean())
        # what the collision rate counts, split by what was touched (a tick can touch two kinds)
        contacts = np.asarray(r["contacts"], dtype=bool)
        out["contact_ticks"] = int(contacts.sum())
        for kind in CONTACT_KINDS:
            out[f"contact_ticks_{kind}"] = self._contact_ticks[kind]
        return out

    # ------------------------------------------------------------------ rendering and lifecycle
    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self.render_mode == "human":
            return None  # the GUI shows the world live
        from gym_uav_formation.render import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.world, *self.render_size, camera=self.camera)
        slots = self._truth[0] + self.schedule.template_at(self.time) if hasattr(self, "_truth") else None
        return self._renderer.render(self._truth[0] if hasattr(self, "_truth") else None, slots=slots)

    def close(self) -> None:
        if getattr(self, "world", None) is not None:
            self.world.close()

    def __getstate__(self) -> dict:
        return {"init_kwargs": self._init_kwargs}

    def __setstate__(self, state: dict) -> None:
        self.__init__(**state["init_kwargs"])
