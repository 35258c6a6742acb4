"""Evaluation metrics of a recorded episode (the paper's Table I / II columns), in one place.

Record an episode as an :class:`EpisodeRecord` (``T`` steps, ``N`` UAVs), call
:func:`compute_metrics`, and average over seeds with :func:`aggregate` ("mean ± std").
All means over steps are plain means over the recorded samples (record at a fixed rate).
Notation: ``p_ti`` position of UAV ``i`` at step ``t``, ``c_t = mean_i p_ti`` the centroid,
``p0_t`` the target, ``d(.)`` the signed distance of :mod:`gym_uav_formation.distance` to the
cylinders only (ground excluded: the swarm flies at a commanded altitude and ground contact is
counted by ``contacts``), ``contact_ti`` the simulator's "UAV ``i`` touched anything during step
``t``" flag.

| key | unit | definition (as computed) | paper column |
|---|---|---|---|
| `tracking_error_m` | m | `mean_t ||c_t - p0_t||` (Euclidean, not squared) | Tra. Err. |
| `max_tracking_error_m` | m | `max_t ||c_t - p0_t||` | |
| `collision_rate_pct` | % of UAV-steps | `100 * (number of (t, i) with contact_ti) / (T * N)` | Col. Rate |
| `any_collision` | 0/1 | `1.0` if any `contact_ti`, else `0.0` (its mean over seeds is the share of episodes with a collision) | |
| `min_obstacle_distance_m` | m | `min_{t,i} d(p_ti)`; negative means penetration; `inf` without cylinders | |
| `mean_obstacle_distance_m` | m | `mean_{t,i} d(p_ti)`: mean distance of each UAV to its nearest cylinder | Obs. Dist. (see note) |
| `min_uav_distance_m` | m | `min_t min_{i<j} ||p_ti - p_tj||` (centre to centre); `inf` if `N < 2` | |
| `mean_uav_distance_m` | m | `mean_{t,i} min_{j!=i} ||p_ti - p_tj||`: mean nearest-neighbour distance | UAV Dist. (see note) |
| `formation_error_pct` | % | `mean_t 100 f(P_t) / ||L_des||_F^2`, `f = ||L(P_t) - L_des||_F^2` (graph Laplacian); `nan` without template | For. Err. |
| `path_length_m` | m | `mean_i sum_t ||p_(t+1)i - p_ti||` | |
| `path_length_per_uav_m` | m, `(N,)` | `sum_t ||p_(t+1)i - p_ti||` per UAV | |
| `target_path_length_m` | m | `sum_t ||p0_(t+1) - p0_t||` | |
| `path_ratio` | - | `mean_{i alive at end} path_i / target_path_length_m`: 1 when the swarm keeps pace, about 2 when it circles its slots; `nan` if the target did not move or no UAV is alive | |
| `mean_speed_mps` | m/s | `mean_{t,i} ||v_ti||` if velocities are recorded, else `path_length_m / duration_s` | |
| `duration_s` | s | `times[-1] - times[0]` | |
| `num_steps`, `num_uavs` | - | `T`, `N` | |

Note on the distance columns: Table I reports, e.g., a 38 % collision rate together with a
0.27 m obstacle distance, which only a *mean* of nearest distances can produce (an episode
minimum would be <= 0 there). Both the minimum (the safety margin actually reached) and the
mean (comparable to Table I) are therefore reported.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Dict, Iterable, List, Mapping, Optional, Sequence

import numpy as np

from gym_uav_formation.distance import signed_distance
from gym_uav_formation.sim.obstacles import CylinderField

__all__ = ["EpisodeRecord", "compute_metrics", "aggregate", "format_mean_std", "contacts_from_geometry", "METRIC_UNITS"]

#: Unit of each scalar metric returned by :func:`compute_metrics`.
METRIC_UNITS: Dict[str, str] = {
    "tracking_error_m": "m",
    "max_tracking_error_m": "m",
    "collision_rate_pct": "% of UAV-steps",
    "any_collision": "0/1",
    "min_obstacle_distance_m": "m",
    "mean_obstacle_distance_m": "m",
    "min_uav_distance_m": "m",
    "mean_uav_distance_m": "m",
    "formation_error_pct": "%",
    "path_length_m": "m",
    "path_length_per_uav_m": "m",
    "target_path_length_m": "m",
    "path_ratio": "",
    "mean_speed_mps": "m/s",
    "duration_s": "s",
    "num_steps": "",
    "num_uavs": "",
}

PercentFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class EpisodeRecord:
    """One recorded episode (arrays are converted to float64 / bool on construction).

    Attributes
    ----------
    times : ``(T,)`` s, strictly increasing.
    positions : ``(T, N, 3)`` m, UAV positions.
    target_positions : ``(T, 3)`` m, target positions at the same times.
    contacts : ``(T, N)`` bool or None
        UAV ``i`` was in contact (with an obstacle, the ground or another UAV, as the
        environment counts it, e.g. ``World.contact_matrix()["any"]``) during step ``t``.
        ``None`` makes the collision metrics ``nan`` (see :func:`contacts_from_geometry`).
    field : CylinderField or None, the obstacles.
    template : ``(N, 3)`` or ``(T, N, 3)`` or None
        Desired formation, fixed or per step (formation switching); ``None`` makes
        ``formation_error_pct`` ``nan``.
    velocities : ``(T, N, 3)`` m/s or None.
    alive : ``(N,)`` bool or None
        Which UAVs are alive at the end of the episode (``path_ratio`` averages over them);
        ``None``: all of them.
    """

    times: np.ndarray
    positions: np.ndarray
    target_positions: np.ndarray
    contacts: Optional[np.ndarray] = None
    field: Optional[CylinderField] = None
    template: Optional[np.ndarray] = None
    velocities: Optional[np.ndarray] = None
    alive: Optional[np.ndarray] = None

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=np.float64).reshape(-1)
        pos = np.asarray(self.positions, dtype=np.float64)
        if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[0] != t.shape[0]:
            raise ValueError(f"positions must be (T, N, 3) with T = len(times) = {t.shape[0]}, got {pos.shape}")
        if t.size == 0 or pos.shape[1] == 0:
            raise ValueError("an episode needs at least one step and one UAV")
        if np.any(np.diff(t) <= 0):
            raise ValueError("times must be strictly increasing")
        tgt = np.broadcast_to(np.asarray(self.target_positions, dtype=np.float64), (t.shape[0], 3)).copy()
        ct = None
        if self.contacts is not None:
            ct = np.asarray(self.contacts, dtype=bool)
            if ct.shape != pos.shape[:2]:
                raise ValueError(f"contacts must be (T, N) = {pos.shape[:2]}, got {ct.shape}")
        tpl = None
        if self.template is not None:
            tpl = np.asarray(self.template, dtype=np.float64)
            if tpl.shape not in (pos.shape[1:], pos.shape):
                raise ValueError(f"template must be (N, 3) or (T, N, 3), got {tpl.shape}")
        vel = None
        if self.velocities is not None:
            vel = np.asarray(self.velocities, dtype=np.float64)
            if vel.shape != pos.shape:
                raise ValueError(f"velocities must be (T, N, 3) = {pos.shape}, got {vel.shape}")
        alive = None
        if self.alive is not None:
            alive = np.asarray(self.alive, dtype=bool).reshape(-1)
            if alive.shape != (pos.shape[1],):
                raise ValueError(f"alive must be (N,) = ({pos.shape[1]},), got {alive.shape}")
        fld = self.field
        if fld is not None and not isinstance(fld, CylinderField):
            fld = CylinderField(np.asarray(fld, dtype=np.float64))
        for name, value in (("times", t), ("positions", pos), ("target_positions", tgt), ("contacts", ct), ("template", tpl), ("velocities", vel), ("field", fld), ("alive", alive)):
            object.__setattr__(self, name, value)

    @property
    def num_steps(self) -> int:
        return self.positions.shape[0]

    @property
    def num_uavs(self) -> int:
        return self.positions.shape[1]


def contacts_from_geometry(positions: np.ndarray, field: Optional[CylinderField], radius: float, ground: bool = False) -> np.ndarray:
    """Geometric contact flags ``(T, N)`` for planners without a physics engine.

    UAV ``i`` (a sphere of ``radius`` m) is in contact at step ``t`` when its centre is within
    ``radius`` of a cylinder (or of the ground if ``ground``), or within ``2 radius`` of another
    UAV. Use the simulator's contacts when there are any.
    """
    pos = np.asarray(positions, dtype=np.float64)
    hit = signed_distance(pos, field, ground=ground) <= radius
    if pos.shape[1] > 1:
        hit |= _nearest_neighbour(pos) <= 2 * radius
    return hit


def _nearest_neighbour(pos: np.ndarray) -> np.ndarray:
    """``(T, N)`` distance of each UAV to its nearest other UAV (m); ``inf`` when ``N == 1``."""
    t_steps, n = pos.shape[:2]
    out = np.empty((t_steps, n))
    step = max(1, (1 << 20) // max(n * n, 1))  # bound the (chunk, N, N) temporary
    eye = np.eye(n, dtype=bool)
    for s in range(0, t_steps, step):
        p = pos[s : s + step]
        diff = p[:, :, None, :] - p[:, None, :, :]
        dist = np.sqrt(np.einsum("tijd,tijd->tij", diff, diff))
        dist[:, eye] = np.inf
        out[s : s + step] = dist.min(axis=2)
    return out


def _default_percent() -> PercentFn:
    from gym_uav_formation.formation import formation_error_percent  # lazy: sibling module

    return formation_error_percent


def compute_metrics(record: EpisodeRecord, *, formation_error_percent_fn: Optional[PercentFn] = None) -> Dict[str, object]:
    """All evaluation metrics of one episode; keys, units and definitions in the module table.

    ``formation_error_percent_fn(positions (T, N, 3), desired (N, 3) or (T, N, 3)) -> (T,)`` defaults to
    :func:`gym_uav_formation.formation.formation_error_percent`. Scalars are Python floats /
    ints; ``path_length_per_uav_m`` is an ``(N,)`` array.
    """
    pos = record.positions
    t_steps, n = pos.shape[:2]
    out: Dict[str, object] = {}

    track = np.linalg.norm(pos.mean(axis=1) - record.target_positions, axis=1)
    out["tracking_error_m"] = float(track.mean())
    out["max_tracking_error_m"] = float(track.max())

    if record.contacts is None:
        out["collision_rate_pct"] = float("nan")
        out["any_collision"] = float("nan")
    else:
        out["collision_rate_pct"] = 100.0 * float(record.contacts.mean())
        out["any_collision"] = float(record.contacts.any())

    d = signed_distance(pos, record.field, ground=False)
    out["min_obstacle_distance_m"] = float(d.min())
    out["mean_obstacle_distance_m"] = float(d.mean())

    nn = _nearest_neighbour(pos)
    out["min_uav_distance_m"] = float(nn.min())
    out["mean_uav_distance_m"] = float(nn.mean())

    if record.template is None:
        out["formation_error_pct"] = float("nan")
    else:
        fn = formation_error_percent_fn or _default_percent()
        # a (T, N, 3) template (one per frame) broadcasts like the (N, 3) one: one vectorized call
        pct = np.asarray(fn(pos, record.template), dtype=np.float64).reshape(t_steps)
        out["formation_error_pct"] = float(pct.mean())

    per_uav = np.linalg.norm(np.diff(pos, axis=0), axis=2).sum(axis=0) if t_steps > 1 else np.zeros(n)
    out["path_length_m"] = float(per_uav.mean())
    out["path_length_per_uav_m"] = per_uav
    tgt = record.target_positions
    target_path = float(np.linalg.norm(np.diff(tgt, axis=0), axis=1).sum()) if t_steps > 1 else 0.0
    out["target_path_length_m"] = target_path
    alive = np.ones(n, dtype=bool) if record.alive is None else record.alive
    out["path_ratio"] = float(per_uav[alive].mean() / target_path) if (target_path > 0 and alive.any()) else float("nan")
    duration = float(record.times[-1] - record.times[0])
    if record.velocities is not None:
        out["mean_speed_mps"] = float(np.linalg.norm(record.velocities, axis=2).mean())
    else:
        out["mean_speed_mps"] = out["path_length_m"] / duration if duration > 0 else float("nan")
    out["duration_s"] = duration
    out["num_steps"] = int(t_steps)
    out["num_uavs"] = int(n)
    return out


def aggregate(metrics: Sequence[Mapping[str, object]], ddof: int = 0) -> Dict[str, Dict[str, object]]:
    """Mean and standard deviation of each metric over episodes / seeds.

    Returns ``{key: {"mean": ..., "std": ..., "n": count}}`` for every key present in all dicts
    whose values are numeric and of equal shape across dicts (arrays are aggregated
    elementwise; e.g. ``path_length_per_uav_m`` is skipped when ``N`` differs). ``std`` uses
    ``ddof`` (0: population std, NumPy's default; 1: sample std); ``nan`` when fewer than
    ``ddof + 1`` values. Non-finite values propagate (an ``inf`` minimum distance gives an
    ``inf`` mean and a ``nan`` std).
    """
    metrics = list(metrics)
    if not metrics:
        return {}
    keys = [k for k in metrics[0] if all(k in m for m in metrics)]
    out: Dict[str, Dict[str, object]] = {}
    for key in keys:
        try:
            vals = [np.asarray(m[key], dtype=np.float64) for m in metrics]
        except (TypeError, ValueError):
            continue
        if any(v.shape != vals[0].shape for v in vals):
            continue
        arr = np.stack(vals)
        with np.errstate(invalid="ignore"):
            mean = arr.mean(axis=0)
            std = arr.std(axis=0, ddof=ddof) if arr.shape[0] > ddof else np.full(arr.shape[1:], np.nan)
        if arr.ndim == 1:
            mean, std = float(mean), float(std)
        out[key] = {"mean": mean, "std": std, "n": arr.shape[0]}
    return out


def format_mean_std(aggregated: Mapping[str, Mapping[str, object]], keys: Optional[Iterable[str]] = None, digits: int = 3) -> Dict[str, str]:
    """``{key: "mean ± std"}`` strings of scalar metrics from :func:`aggregate`, for tables."""
    keys = list(aggregated) if keys is None else list(keys)
    out = {}
    for key in keys:
        a = aggregated[key]
        if np.ndim(a["mean"]) == 0:
            out[key] = f"{a['mean']:.{digits}f} ± {a['std']:.{digits}f}"
    return out
