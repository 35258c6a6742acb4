"""A collision shield from the UAV's own sensing: which primitives stay clear of what the voxel map shows.

Why: in full physics any touch of a cylinder flips a Crazyflie, and a learned policy that grazes
obstacles now and then loses most of its swarm (``policies/pretrained/README.md``). The shield is
decentralized and uses only the agent's observation: its velocity (``self[0:3]``, heading frame)
and the depth channel of its voxel image (``voxels[0]``). Nothing privileged is read.

For every UAV and candidate primitive (with the refinement the controller would use with it):

1. plan the reference with the env's own planner in the heading frame, from the origin, the
   observed velocity and zero acceleration (the acceleration is not observed);
2. sample it over ``horizon`` seconds;
3. score each sample against the depth image *eroded* by ``margin`` (the nearest depth within
   ``margin`` laterally and vertically, minus ``margin`` forward), and keep the worst: the
   clearance in metres along the heading. Ground rows, columns hidden behind a cylinder beside
   the UAV and obstacles count as occupied; samples outside the window (behind the sensor plane,
   beyond its sides or depth) are unknown and count as free. An all-zero image (``sensing=None``,
   or a kinematic UAV inside a cylinder) carries no map, so that UAV's obstacle term is skipped.

Neighbours (optional, from the ``nodes`` rows of the observation): each other UAV is predicted
at constant velocity, ``p_ij + v_j t``, over ``neighbour_horizon`` seconds (they replan too, so
the look-ahead is shorter), and a sample closer than ``neighbour_margin`` to one of them has
negative clearance as well.

A primitive is *safe* when its clearance is positive. :func:`shield_choice` keeps the
controller's preference order among the safe ones and falls back to the largest clearance when
none is safe. All maths is batched over (N, P) with numpy.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

from gym_uav_formation.planning.planner import plan_primitives
from gym_uav_formation.planning.primitives import PrimitiveLibrary, RefinementBounds
from gym_uav_formation.sensing.config import SensorConfig
from gym_uav_formation.sim.crazyflie import CrazyflieParams, load_crazyflie

__all__ = ["eroded_depth", "path_clearance", "point_clearance", "primitive_clearance", "shield_choice", "ShieldedController"]


def eroded_depth(depth_channel: np.ndarray, config: SensorConfig, margin: float,
                 open_far_face: bool = False) -> np.ndarray:
    """(N, nz, ny) depth channel in [0, 1] -> (N, nz, ny) metres to the nearest obstacle face within ``margin``.

    A min-filter over a square of half-width ``ceil(margin / resolution)`` cells, minus ``margin``.
    ``open_far_face``: a column whose ray hit nothing within range (depth 1) reads ``+inf``, not the
    range, so the window's far face is not eroded into a wall ``margin`` in front of it; a column
    within the filter's reach of a hit still reads that hit.
    """
    raw = np.asarray(depth_channel, dtype=np.float32)
    if open_far_face:
        raw = np.where(raw >= 1.0, np.float32(np.inf), raw)
    scale = np.float32(config.depth)  # float32: the map's own precision
    r = int(np.ceil(max(margin, 0.0) / config.resolution - 1e-9))
    if r == 0:
        return raw * scale - margin
    # separable min-filter with edge padding (the window's border is not an obstacle)
    n, nz, ny = raw.shape
    p = np.empty((n, nz + 2 * r, ny + 2 * r), dtype=np.float32)  # filled by hand: np.pad costs more than the filter
    d = np.multiply(raw, scale, out=p[:, r:r + nz, r:r + ny])  # scaled straight into the padded block
    p[:, :r, r:r + ny] = d[:, :1]
    p[:, r + nz:, r:r + ny] = d[:, -1:]
    p[:, :, :r] = p[:, :, r:r + 1]
    p[:, :, r + ny:] = p[:, :, r + ny - 1:r + ny]
    out = _window_min(_window_min(p, 2 * r + 1, axis=1), 2 * r + 1, axis=2)
    return np.subtract(out, margin, out=out)  # in place: out is the filter's own temporary (r >= 1)


def _window_min(a: np.ndarray, width: int, axis: int) -> np.ndarray:
    """Sliding minimum over ``width`` entries along ``axis`` (the output is ``width - 1`` shorter).

    By doubling: minima over 2, 4, ... entries, then two overlapping windows of the largest power of
    two; ``ceil(log2(width))`` operations instead of ``width - 1``, and exact (a min rounds nothing).
    """
    def part(x: np.ndarray, start: int, length: int) -> np.ndarray:
        idx = [slice(None)] * x.ndim
        idx[axis] = slice(start, start + length)
        return x[tuple(idx)]

    out_len = a.shape[axis] - width + 1
    span, m = 1, a
    while 2 * span <= width:
        m = np.minimum(part(m, 0, m.shape[axis] - span), part(m, span, m.shape[axis] - span))
        span *= 2
    if span < width:
        m = np.minimum(part(m, 0, out_len), part(m, width - span, out_len))
    return part(m, 0, out_len)


def point_clearance(points: np.ndarray, depth_m: np.ndarray, config: SensorConfig) -> np.ndarray:
    """Clearance (m) of heading-frame points (N, ..., 3) against per-UAV depth maps (N, nz, ny).

    ``depth - x`` in the point's column; ``+inf`` for points outside the window (unknown = free).
    """
    pts = np.asarray(points, dtype=np.float64)
    n = pts.shape[0]
    flat = pts.reshape(n, -1, 3)
    col = np.floor((config.width / 2 - flat[..., 1]) / config.resolution).astype(np.int64)
    row = np.floor((config.height / 2 - flat[..., 2]) / config.resolution).astype(np.int64)
    x = flat[..., 0]
    # 0 <= i < n as one unsigned comparison (a negative index wraps to a huge one)
    inside = (col.view(np.uint64) < config.ny) & (row.view(np.uint64) < config.nz) & (x >= 0) & (x <= config.depth)
    np.clip(row, 0, config.nz - 1, out=row)
    np.clip(col, 0, config.ny - 1, out=col)
    cells = (np.arange(n)[:, None] * config.nz + row) * config.ny + col  # flat index into (N, nz, ny)
    depth = np.ravel(depth_m)[cells]
    out = np.where(inside, depth - x, np.inf)
    return out.reshape(pts.shape[:-1])


def primitive_clearance(
    velocity: np.ndarray,
    voxels: np.ndarray,
    primitives: np.ndarray,
    refine: np.ndarray,
    *,
    horizon: float = 1.0,
    margin: float = 0.3,
    samples: int = 11,
    config: SensorConfig = SensorConfig(),
    library: Optional[PrimitiveLibrary] = None,
    params: Optional[CrazyflieParams] = None,
    bounds: Optional[RefinementBounds] = None,
    timing: str = "mean-speed",
    neighbours: Optional[np.ndarray] = None,
    neighbour_mask: Optional[np.ndarray] = None,
    neighbour_margin: float = 0.4,
    neighbour_horizon: float = 0.5,
) -> np.ndarray:
    """Worst clearance (m) over ``horizon`` seconds of each candidate: (N, P).

    Args:
        velocity: (N, 3) observed velocities in the heading frame (``obs["self"][:3]``).
        voxels: (N, 3, nz, ny) voxel images (only channel 0, depth, is read).
        primitives: (N, P) or (P,) primitive indices.
        refine: (N, P, 9) refinements in [-1, 1] (one per candidate).
        neighbours: (N, M, >= 6) ``[p_ij, v_j, ...]`` rows in the heading frame (``obs["nodes"][1:]``).
        neighbour_mask: (N, M) 1 for real rows (``obs["mask"][1:]``); default all real.
        library, bounds, timing: the env's action semantics (``env.planner_kwargs``); default the env's defaults.
    """
    velocity = np.asarray(velocity, dtype=np.float64)
    voxels = np.asarray(voxels)
    n = velocity.shape[0]
    if velocity.shape != (n, 3) or voxels.ndim != 4 or voxels.shape[0] != n or voxels.shape[2:] != config.image_shape[1:]:
        raise ValueError(f"velocity must be (N, 3) and voxels (N, 3, {config.nz}, {config.ny}); got {velocity.shape} and {voxels.shape}")
    prims = np.broadcast_to(np.asarray(primitives), (n, np.shape(primitives)[-1]))
    p = prims.shape[1]
    refine = np.asarray(refine, dtype=np.float64)
    if refine.shape != (n, p, 9):
        raise ValueError(f"refine must have shape ({n}, {p}, 9), got {refine.shape}")
    _check_settings(horizon, margin)
    if samples < 2:
        raise ValueError(f"samples must be >= 2, got {samples}")
    params = load_crazyflie() if params is None else params
    v0 = np.repeat(velocity, p, axis=0)
    traj = plan_primitives(np.zeros_like(v0), v0, np.zeros_like(v0), prims.reshape(-1), np.clip(refine.reshape(-1, 9), -1, 1),
                           np.zeros(n * p), params, library=library or PrimitiveLibrary(), bounds=bounds, timing=timing)
    times = np.linspace(horizon / samples, horizon, samples)
    pts = traj.evaluate(times).reshape(samples, n, p, 3).transpose(1, 2, 0, 3)  # (N, P, S, 3)
    return path_clearance(pts, times, voxels, margin=margin, config=config, neighbours=neighbours,
                          neighbour_mask=neighbour_mask, neighbour_margin=neighbour_margin,
                          neighbour_horizon=neighbour_horizon)


def path_clearance(
    points: np.ndarray,
    times: np.ndarray,
    voxels: np.ndarray,
    *,
    margin: float = 0.3,
    config: SensorConfig = SensorConfig(),
    neighbours: Optional[np.ndarray] = None,
    neighbour_mask: Optional[np.ndarray] = None,
    neighbour_margin: float = 0.4,
    neighbour_horizon: float = 0.5,
    open_far_face: bool = False,
) -> np.ndarray:
    """Worst clearance (m) of sampled heading-frame paths: points (N, P, S, 3) at ``times`` (S,) -> (N, P).

    Steps 3 and the neighbour test of the module docstring; :func:`primitive_clearance` and
    :mod:`gym_uav_formation.action_mask` score their paths with it. ``open_far_face``: see
    :func:`eroded_depth`.
    """
    n = points.shape[0]
    depth = eroded_depth(voxels[:, 0], config, margin, open_far_face)
    clear = point_clearance(points, depth, config).min(axis=-1)
    blind = ~np.asarray(voxels).reshape(n, -1).any(axis=1)  # no map at all: nothing to check against
    clear[blind] = np.inf
    if neighbours is not None:
        clear = np.minimum(clear, _neighbour_clearance(points, times, neighbours, neighbour_mask, neighbour_margin,
                                                       neighbour_horizon))
    return clear


def _neighbour_clearance(pts: np.ndarray, times: np.ndarray, neighbours: np.ndarray, mask: Optional[np.ndarray],
                         margin: float, horizon: float) -> np.ndarray:
    """(N, P) worst ``distance - margin`` to constant-velocity neighbours over the first ``horizon`` seconds."""
    nb = np.asarray(neighbours, dtype=np.float64)
    n = pts.shape[0]
    if nb.ndim != 3 or nb.shape[0] != n or nb.shape[2] < 6:
        raise ValueError(f"neighbours must have shape ({n}, M, >= 6), got {nb.shape}")
    real = np.ones(nb.shape[:2], bool) if mask is None else np.asarray(mask) > 0.5
    keep = real.any(axis=0)  # padding columns that no UAV uses cost nothing
    nb, real = nb[:, keep], real[:, keep]
    if nb.shape[1] == 0:
        return np.full(pts.shape[:2], np.inf)
    early = times <= horizon + 1e-9
    pred = nb[:, :, None, :3] + nb[:, :, None, 3:6] * times[None, None, early, None]  # (N, M, S', 3)
    pred[~real] = np.inf  # rows that are padding are infinitely far
    diff = pts[:, :, None, early, :] - pred[:, None]  # (N, P, M, S', 3)
    # the squared distance as np.linalg.norm sums it; sqrt after the min (monotone, so the same numbers)
    gap2 = np.add.reduce(diff * diff, axis=-1).min(axis=(2, 3))
    return np.sqrt(gap2) - margin


def env_planning(env_info: Optional[dict]) -> dict:
    """The ``bounds`` and ``timing`` keywords of :func:`primitive_clearance` that match the env in
    ``env_info`` (a controller's ``reset`` argument); empty, so the defaults, without one."""
    env = (env_info or {}).get("env")
    return {k: v for k, v in getattr(env, "planner_kwargs", {}).items() if k in ("bounds", "timing")}


def _check_settings(horizon: float, margin: float) -> None:
    if not (np.isfinite(horizon) and horizon > 0) or not (np.isfinite(margin) and margin >= 0):
        raise ValueError(f"shield horizon must be > 0 s and margin >= 0 m, got horizon={horizon!r}, margin={margin!r}")


def shield_choice(preference: np.ndarray, clearance: np.ndarray) -> np.ndarray:
    """Per row, the most preferred candidate with positive clearance, else the clearest one: (N,) column indices.

    ``preference`` (N, P): higher is better (logits, or minus an angle). ``clearance`` (N, P).
    """
    safe = clearance > 0
    pref = np.where(safe, preference, -np.inf)
    best_safe = np.argmax(pref, axis=1)
    clearest = np.argmax(clearance, axis=1)
    return np.where(safe.any(axis=1), best_safe, clearest)


class ShieldedController:
    """Wraps any ``act``-protocol controller: an action whose primitive is not safe gets the safe
    primitive nearest in direction to it, with the same refinement (see the module docstring).

    Args:
        inner: the controller to shield.
        horizon, margin: look-ahead (s) and clearance margin (m) of :func:`primitive_clearance`.
    """

    def __init__(self, inner: Any, horizon: float = 1.0, margin: float = 0.3, config: SensorConfig = SensorConfig(),
                 library: Optional[PrimitiveLibrary] = None) -> None:
        _check_settings(horizon, margin)
        self.inner, self.horizon, self.margin, self.config = inner, float(horizon), float(margin), config
        self.library = library or PrimitiveLibrary()
        ends = self.library.local_endpoints()
        dirs = ends / np.linalg.norm(ends, axis=1, keepdims=True)
        self._cos = dirs @ dirs.T  # (P, P) cosine between primitive directions
        self._params = load_crazyflie()
        self.interventions = 0
        self._plan: dict = {}  # the env's planning keywords, set by reset

    def reset(self, env_info: Optional[dict] = None) -> None:
        if hasattr(self.inner, "reset"):
            self.inner.reset(env_info)
        self.interventions = 0
        self._plan = env_planning(env_info)

    def act(self, observations: dict) -> dict:
        actions = self.inner.act(observations)
        agents = list(actions)
        if not agents:
            return actions
        k = np.array([int(actions[a]["primitive"]) for a in agents])
        u = np.stack([np.asarray(actions[a]["refine"], dtype=np.float64) for a in agents])
        n, p = len(agents), self.library.n_primitives
        clear = primitive_clearance(np.stack([observations[a]["self"][:3] for a in agents]),
                                    np.stack([observations[a]["voxels"] for a in agents]),
                                    np.arange(p), np.repeat(u[:, None], p, axis=1),
                                    horizon=self.horizon, margin=self.margin, config=self.config,
                                    library=self.library, params=self._params, **self._plan,
                                    neighbours=np.stack([observations[a]["nodes"][1:] for a in agents]),
                                    neighbour_mask=np.stack([observations[a]["mask"][1:] for a in agents]))
        choice = shield_choice(self._cos[k], clear)
        self.interventions += int((choice != k).sum())
        return {a: {"primitive": int(choice[i]), "refine": u[i].astype(np.float32)} for i, a in enumerate(agents)}
