"""The primitive mask: which of the 15 motion primitives stay clear, from one agent's observation alone.

The shield of :mod:`gym_uav_formation.shield` tests each primitive with the refinement that a
controller gives it, so for a learned policy its verdict moves with the network's weights. The mask
here is a fixed rule on the observation, so a policy can be trained with it (a masked categorical:
the same mask in rollouts, log-probabilities and entropy) and deployed with it.

For every primitive ``k`` of the library the rule scores one **nominal segment**:

- the refinement's distance and angle offsets are zero (the primitive's own endpoint, ``d`` ahead
  along its direction), the terminal acceleration is zero;
- the terminal velocity points along the primitive's direction at the current speed, but at least
  ``cruise_speed`` (1 m/s) and at most the refinement's speed bound: under the mean-speed timing rule
  the segment then keeps the UAV's pace and turns it toward ``k`` (from hover it starts at the
  cruise speed);
- the quintic starts at the observed velocity (``self[0:3]``, heading frame, clipped to the planning
  speed limit) with zero acceleration (the acceleration is not observed) and lasts the planner's
  nominal duration ``T0`` (:func:`~gym_uav_formation.planning.nominal_duration`). The planner's
  time-scaling ladder is not run (it would cost about 1 ms per UAV): where the planner keeps
  ``T0``, the two paths are the same, and a test checks it.

The path is sampled over ``horizon`` seconds and scored with the shield's
:func:`~gym_uav_formation.shield.path_clearance` against the depth channel of the voxel map eroded
by ``margin`` and against the other UAVs of ``nodes`` at constant velocity. A primitive is allowed
when its clearance is positive; a row where none is keeps its clearest primitive (or, with
:attr:`MaskConfig.fallback_tolerance`, every one nearly as clear), so a mask is never empty.
All maths is batched over (N, P) with numpy, and reads nothing but the observation.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Mapping, Optional, Sequence

import numpy as np

from gym_uav_formation.planning.feasibility import T_MAX, T_MIN, nominal_duration, resolve_limits
from gym_uav_formation.planning.limits import DynamicLimits
from gym_uav_formation.planning.primitives import PrimitiveLibrary, RefinementBounds
from gym_uav_formation.planning.quintic import quintic_coefficients
from gym_uav_formation.sensing.config import SensorConfig
from gym_uav_formation.shield import path_clearance
from gym_uav_formation.sim.crazyflie import CrazyflieParams

__all__ = ["BRAKE_REFINEMENT", "MaskConfig", "boxed_in", "brake_where_boxed_in", "mask_from_clearance", "nominal_paths",
           "nominal_refinements", "primitive_clearances", "primitive_mask", "observation_mask", "observations_mask"]

BRAKE_REFINEMENT = np.array([-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
"""The refinement of :attr:`MaskConfig.fallback_brake`: the shortest distance (``d - delta_d``, 0.5 m by default)
along the primitive's own direction, ending at rest (terminal velocity and acceleration 0)."""
BRAKE_REFINEMENT.setflags(write=False)

PLANNER_SAMPLE_MARGIN = 0.01
"""The planner's default ``sample_margin``: its nominal duration uses limits shrunk by 1 %."""


@dataclass(frozen=True)
class MaskConfig:
    """Parameters of the primitive mask (module docstring).

    Attributes:
        horizon: look-ahead of the path test [s].
        margin: clearance kept from what the depth map shows [m].
        samples: path samples over the horizon.
        cruise_speed: floor of the nominal terminal speed [m/s] (from hover the segment starts moving).
        neighbours: also test the other UAVs of ``nodes`` (constant velocity).
        neighbour_margin: distance kept from them [m].
        neighbour_horizon: look-ahead of the neighbour test [s] (they replan too).
        open_far_face: a free depth column (its ray hit nothing within range) does not block path
            points beyond ``range - margin``. Off (the default, and every policy before the sixth
            session): the window's far face, eroded by ``margin``, reads as a wall, which with a 2 s
            horizon closes the forward primitives above about 2.4 m/s for no obstacle at all.
        fallback_tolerance: which primitives a row keeps when none is clear. ``None`` (the
            default, and every policy before the tenth session): the clearest alone, ties going to
            the lowest index. A number ``t >= 0``: every primitive within ``t`` metres of the
            clearest, so the policy chooses among them. Why: a path into the eroded ground scores
            ``-margin - x`` at its first sample there, the same for every primitive that reaches it
            at that ``x``; a UAV descending near the ground then had the widest turns tied, up and down
            alike, and kept index 0, the lower-right primitive, where its teacher climbed (``policies/pretrained/campaign/README.md``).
        fallback_brake: where no primitive is clear, the fallback is also a stop: the refinement becomes
            :data:`BRAKE_REFINEMENT` (the shortest segment along the fallback primitive, ending at rest), whatever
            the controller gave (:func:`brake_where_boxed_in`). The env applies it to the actions it flies, and
            :class:`policies.controllers.PolicyController` to the actions it returns. Off (the default, and every
            policy before the twenty-first session). Why: of 35 UAVs that ``pb17`` lost on validation seeds, 34
            had no clear primitive at their last decision, 31 of them for 1 s or more, and flew on at the
            network's refinement; braking there lost 8 against 35 on the same 2400 validation UAVs, with no
            retraining (``policies/pretrained/campaign/README.md``).
    """

    horizon: float = 1.0
    margin: float = 0.3
    samples: int = 11
    cruise_speed: float = 1.0
    neighbours: bool = True
    neighbour_margin: float = 0.4
    neighbour_horizon: float = 0.5
    open_far_face: bool = False
    fallback_tolerance: Optional[float] = None
    fallback_brake: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.fallback_brake, (bool, np.bool_)):
            raise TypeError(f"MaskConfig.fallback_brake must be a bool, got {self.fallback_brake!r}")
        t = self.fallback_tolerance
        if t is not None and (isinstance(t, bool) or not (np.isfinite(t) and t >= 0)):
            raise ValueError(f"MaskConfig.fallback_tolerance must be None or finite and >= 0, got {t!r}")
        for name in ("horizon", "neighbour_horizon"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"MaskConfig.{name} must be > 0 s, got {v!r}")
        for name in ("margin", "cruise_speed", "neighbour_margin"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"MaskConfig.{name} must be finite and >= 0, got {v!r}")
        if isinstance(self.samples, bool) or int(self.samples) != self.samples or self.samples < 2:
            raise ValueError(f"MaskConfig.samples must be an integer >= 2, got {self.samples!r}")


def _limits(params: CrazyflieParams | DynamicLimits | None) -> DynamicLimits:
    return resolve_limits(params).shrunk(1.0 - PLANNER_SAMPLE_MARGIN)


@functools.lru_cache(maxsize=16)
def _directions(library: PrimitiveLibrary) -> tuple[np.ndarray, np.ndarray]:
    ends = library.local_endpoints()
    ends.setflags(write=False)
    dirs = ends / np.linalg.norm(ends, axis=1, keepdims=True)
    dirs.setflags(write=False)
    return ends, dirs


def _terminal_speed(velocity: np.ndarray, bounds: RefinementBounds, cruise_speed: float) -> np.ndarray:
    speed = np.linalg.norm(velocity, axis=-1)
    return np.minimum(np.maximum(speed, cruise_speed), bounds.max_speed)


def nominal_refinements(velocity: np.ndarray, library: PrimitiveLibrary, bounds: RefinementBounds,
                        cruise_speed: float = 1.0) -> np.ndarray:
    """(N, P, 9) refinements of the nominal segments, in [-1, 1]: what the env flies for them."""
    velocity = np.asarray(velocity, dtype=np.float64)
    _, dirs = _directions(library)
    u = np.zeros((velocity.shape[0], library.n_primitives, 9))
    if bounds.max_speed > 0:
        frac = _terminal_speed(velocity, bounds, cruise_speed) / bounds.max_speed
        u[..., 3:6] = dirs[None] * frac[:, None, None]
    return u


def nominal_paths(velocity: np.ndarray, times: np.ndarray, *, library: PrimitiveLibrary, bounds: RefinementBounds,
                  params: CrazyflieParams | DynamicLimits | None = None, timing: str = "mean-speed",
                  cruise_speed: float = 1.0) -> np.ndarray:
    """Heading-frame positions (N, P, S, 3) of the nominal segments at ``times`` (S,), held past their end."""
    velocity = np.asarray(velocity, dtype=np.float64)
    limits = _limits(params)
    n, p = velocity.shape[0], library.n_primitives
    ends, dirs = _directions(library)  # (P, 3): endpoints at distance d, unit directions
    v_t = dirs[None] * _terminal_speed(velocity, bounds, cruise_speed)[:, None, None]  # (N, P, 3)
    v_t = limits.clip_velocity(v_t)
    v0 = np.broadcast_to(limits.clip_velocity(velocity)[:, None], (n, p, 3))
    pt = np.broadcast_to(ends[None], (n, p, 3))
    zero = np.zeros((n, p, 3))
    dur = nominal_duration(pt.reshape(-1, 3), limits, v0=v0.reshape(-1, 3), vT=v_t.reshape(-1, 3),
                           timing=timing).reshape(n, p)
    coeffs = quintic_coefficients(zero, v0, zero, pt, v_t, zero, dur)  # (N, P, 3, 6)
    te = np.minimum(np.asarray(times, dtype=np.float64)[None, None, :], dur[..., None])  # (N, P, S)
    powers = te[..., None] ** np.arange(6)  # (N, P, S, 6)
    return np.einsum("npsj,npaj->npsa", powers, coeffs)


@functools.lru_cache(maxsize=16)
def _sample_times(horizon: float, samples: int) -> np.ndarray:
    times = np.linspace(horizon / samples, horizon, samples)
    times.setflags(write=False)
    return times


@functools.lru_cache(maxsize=16)
def _common_radius(library: PrimitiveLibrary) -> Optional[float]:
    """The endpoints' common distance ``d``, or None where they differ (then :func:`nominal_paths` is used)."""
    norms = np.linalg.norm(_directions(library)[0], axis=1)
    return float(norms.mean()) if np.ptp(norms) <= 1e-12 * max(1.0, float(norms.max())) else None


def _hermite_paths(velocity: np.ndarray, times: np.ndarray, *, library: PrimitiveLibrary, bounds: RefinementBounds,
                   limits: DynamicLimits, cruise_speed: float, radius: float) -> np.ndarray:
    """:func:`nominal_paths` for a library whose endpoints share one distance (mean-speed timing), in a
    dozen array operations: the cost of the mask is in call overhead, not arithmetic.

    Every nominal segment of a UAV then has the same duration ``T = 2 d / (|v0| + |vT|)`` (clipped to
    [0.5, 30] s), and with zero accelerations the quintic is ``p(t) = T h1(s) v0 + T h4(s) vT + h5(s) pT``
    (quintic Hermite basis, ``s = min(t, T) / T``). Since ``vT`` and ``pT`` both point along the
    primitive's direction, each path is ``a(t) v0 + b(t) dir_k`` with scalars ``a, b`` per UAV and time.
    Equal to :func:`nominal_paths` to rounding (a test checks it).
    """
    _, dirs = _directions(library)
    speed = np.linalg.norm(velocity, axis=-1)  # (N,)
    s_t = np.minimum(_terminal_speed(velocity, bounds, cruise_speed), limits.max_speed)  # |clip_velocity(dir * s)|
    v0 = limits.clip_velocity(velocity)
    s_0 = np.minimum(speed, limits.max_speed)
    total = s_0 + s_t
    dur = np.where(total > 0, 2.0 * radius / np.where(total > 0, total, 1.0), np.inf)
    dur = np.minimum(np.maximum(T_MIN, dur), T_MAX)[:, None]  # nominal_duration's default bounds
    s = np.minimum(np.asarray(times, dtype=np.float64)[None, :], dur) / dur  # (N, S)
    s3 = s ** 3
    h1 = s + s3 * (-6.0 + s * (8.0 - 3.0 * s))
    h4 = s3 * (-4.0 + s * (7.0 - 3.0 * s))
    h5 = s3 * (10.0 + s * (-15.0 + 6.0 * s))
    a = dur * h1
    b = dur * h4 * s_t[:, None] + radius * h5
    return a[:, None, :, None] * v0[:, None, None, :] + b[:, None, :, None] * dirs[None, :, None, :]


def primitive_clearances(
    velocity: np.ndarray,
    voxels: np.ndarray,
    nodes: Optional[np.ndarray] = None,
    node_mask: Optional[np.ndarray] = None,
    *,
    config: MaskConfig = MaskConfig(),
    sensor: SensorConfig = SensorConfig(),
    library: Optional[PrimitiveLibrary] = None,
    bounds: Optional[RefinementBounds] = None,
    params: CrazyflieParams | DynamicLimits | None = None,
    timing: str = "mean-speed",
) -> np.ndarray:
    """Worst clearance (m) of every primitive's nominal segment: (N, P).

    Args:
        velocity: (N, 3) observed velocities in the heading frame (``obs["self"][:3]``).
        voxels: (N, 3, nz, ny) voxel images (``obs["voxels"]``; channel 0, depth, is read).
        nodes: (N, M, >= 6) graph rows (``obs["nodes"]``; row 0 is the agent itself and is skipped).
        node_mask: (N, M) 1 for a real row (``obs["mask"]``).
        library, bounds, params, timing: the env's action semantics (``env.planner_kwargs``).
    """
    velocity = np.asarray(velocity, dtype=np.float64)
    voxels = np.asarray(voxels)
    n = velocity.shape[0] if velocity.ndim == 2 else -1
    if velocity.shape != (n, 3) or voxels.shape != (n,) + sensor.image_shape:
        raise ValueError(f"velocity must be (N, 3) and voxels (N, {', '.join(map(str, sensor.image_shape))}); "
                         f"got {velocity.shape} and {voxels.shape}")
    if not (np.all(np.isfinite(velocity)) and np.all(np.isfinite(voxels))):
        raise ValueError("velocity and voxels must be finite")
    library = library or PrimitiveLibrary()
    limits = resolve_limits(params)
    bounds = bounds or RefinementBounds.from_params(library=library, limits=limits)
    times = _sample_times(config.horizon, config.samples)
    radius = _common_radius(library)
    if timing == "mean-speed" and radius is not None:
        pts = _hermite_paths(velocity, times, library=library, bounds=bounds, limits=_limits(limits),
                             cruise_speed=config.cruise_speed, radius=radius)
    else:
        pts = nominal_paths(velocity, times, library=library, bounds=bounds, params=limits, timing=timing,
                            cruise_speed=config.cruise_speed)
    neighbours = others = None
    if config.neighbours and nodes is not None:
        nodes = np.asarray(nodes, dtype=np.float64)
        if nodes.ndim != 3 or nodes.shape[0] != n or nodes.shape[2] < 6:
            raise ValueError(f"nodes must have shape ({n}, M, >= 6), got {nodes.shape}")
        neighbours = nodes[:, 1:]
        others = None if node_mask is None else np.asarray(node_mask)[:, 1:]
    return path_clearance(pts, times, voxels, margin=config.margin, config=sensor, neighbours=neighbours,
                          neighbour_mask=others, neighbour_margin=config.neighbour_margin,
                          neighbour_horizon=config.neighbour_horizon, open_far_face=config.open_far_face)


def mask_from_clearance(clearance: np.ndarray, tolerance: Optional[float] = None) -> np.ndarray:
    """(N, P) int8: 1 where the clearance is positive; a row with none keeps its clearest primitive
    (``tolerance`` None; ties: the lowest index) or every primitive within ``tolerance`` of it."""
    allowed = clearance > 0
    empty = ~allowed.any(axis=1)
    if empty.any():
        rows = clearance[empty]
        if tolerance is None:
            allowed[np.flatnonzero(empty), np.argmax(rows, axis=1)] = True
        else:
            allowed[empty] = rows >= rows.max(axis=1, keepdims=True) - tolerance
    return allowed.astype(np.int8)


def boxed_in(clearance: np.ndarray) -> np.ndarray:
    """(N,) bool: the rows of an (N, P) clearance with no clear primitive (the mask keeps only its fallback)."""
    return ~(np.asarray(clearance) > 0).any(axis=1)


def brake_where_boxed_in(refine: np.ndarray, boxed: np.ndarray) -> np.ndarray:
    """A copy of the (N, 9) refinements with :data:`BRAKE_REFINEMENT` in the rows where ``boxed`` (N,) is true
    (:func:`boxed_in` of their clearances)."""
    refine = np.array(refine, dtype=np.result_type(refine, np.float32), copy=True)
    rows = np.asarray(boxed, dtype=bool)
    if refine.shape != (rows.shape[0], BRAKE_REFINEMENT.shape[0]):
        raise ValueError(f"refine must be (N, 9) with N = {rows.shape[0]} clearance rows, got {refine.shape}")
    refine[rows] = BRAKE_REFINEMENT
    return refine


def primitive_mask(velocity: np.ndarray, voxels: np.ndarray, nodes: Optional[np.ndarray] = None,
                   node_mask: Optional[np.ndarray] = None, **kwargs) -> np.ndarray:
    """(N, P) int8 mask of the allowed primitives (module docstring); keywords of :func:`primitive_clearances`."""
    config = kwargs.get("config")  # the default config's tolerance is None
    tolerance = None if config is None else config.fallback_tolerance
    return mask_from_clearance(primitive_clearances(velocity, voxels, nodes, node_mask, **kwargs), tolerance)


def observations_mask(observations: Sequence[Mapping[str, np.ndarray]], **kwargs) -> np.ndarray:
    """The masks of several agents' observation dicts (``self``, ``voxels``, ``nodes``, ``mask``), in one batch: (N, P) int8.

    A pure function of those observations (and of the action semantics in ``kwargs``): no env is needed.
    """
    for obs in observations:
        for key in ("self", "voxels", "nodes", "mask"):
            if key not in obs:
                raise KeyError(f"the observation has no {key!r} entry; it needs self, voxels, nodes and mask")
    return primitive_mask(np.stack([np.asarray(o["self"])[:3] for o in observations]),
                          np.stack([o["voxels"] for o in observations]), np.stack([o["nodes"] for o in observations]),
                          np.stack([o["mask"] for o in observations]), **kwargs)


def observation_mask(observation: Mapping[str, np.ndarray], **kwargs) -> np.ndarray:
    """The mask of one agent's observation dict: (P,) int8 (:func:`observations_mask` of one)."""
    return observations_mask([observation], **kwargs)[0]
