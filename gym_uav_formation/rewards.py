"""Composite reward of the paper (Sec. IV.E, eq. 8), computed from sampled trajectories.

.. math::  r = \\lambda_f r_f + \\lambda_t r_t + \\lambda_o r_o + \\lambda_s r_s

with the paper's weights ``lambda_f = 1.0, lambda_t = 1.5, lambda_o = 2.0, lambda_s = 0.1``
(Sec. V.A). Each term is a Riemann sum over ``M`` samples taken every ``dt`` seconds, exactly as
the paper writes it (``sum_0^{T/dt} ... * dt``; :func:`sample_times` gives those ``M = floor(T/dt)+1``
sample times ``0, dt, ..., T``):

=======  =================================================  ==========  =================
term     definition (sum over samples ``k``)                 unit        scope
=======  =================================================  ==========  =================
``r_f``  ``-sum_k f(P_k) * dt``, ``f = ||L - L_des||_F^2``   s           team (shared)
``r_t``  ``-sum_k ||mean_i p_ik - p0_k||^2 * dt``            m^2 s       team (shared)
``r_o``  ``-sum_k exp(-d(p_ik) + d0) * dt``                  s           per UAV ``i``
``r_s``  ``-sum_k ||d^4 p_ik / dt^4 / s_ref||^2 * dt``       s           per UAV ``i``
``r_z``  ``-sum_k log(R(P_k) / R(O))^2 * dt`` (not in eq. 8) s           team (shared)
=======  =================================================  ==========  =================

Choices (the paper leaves them open):

* **Formation size** ``r_z`` (weight ``lambda_z``, default 0: eq. 8 as the paper writes it). The
  graph-Laplacian error ``f`` is invariant to scale, and ``r_t`` scores only the centroid, so eq. 8
  leaves the size of the formation free. ``R`` is the RMS distance of the UAVs from their centroid
  (of the swarm ``P_k``, and of the template ``O``); the log ratio makes twice and half the size
  cost the same. Policies trained without it drift to a size they pick: ``policies/pretrained``'s
  holds a 6-UAV ring at about twice the template's radius and a 4-UAV square at about four times
  (the paper's Table I has its swarms near the template's 2 m spacing). ``lambda_z > 0`` is a
  deviation from the paper, and is reported wherever it is used.

* **Snap scale** ``s_ref = snap_scale`` (default 100 m s^-4, about ``sqrt(12) a_max / tau^2`` for the
  Crazyflie at the 0.5 s decision period ``tau``: the RMS snap of the smoothest change of the
  acceleration by ``a_max`` = 7.85 m/s^2 within one decision). The paper's raw ``sum ||snap||^2 dt``
  (m^2 s^-7) depends on the segment timing by orders of magnitude (a quintic's snap scales as
  ``D / T^4``): with the raw term ``lambda_s = 0.1`` swamped every other term, and training had to
  use ``lambda_s = 1e-4``. Divided by ``s_ref^2`` the term is in seconds, like ``r_f`` and ``r_o``,
  and the paper's weights are usable: for IAPF on paper-medium (kinematic, seeds 100-102) the
  weighted terms per decision have medians of about 0.11 (snap), 0.29 (obstacles), 0.013 (tracking)
  and 0.006 (formation) (``examples/reward_terms.py``; docs/segment_timing.md, "Reward scale").
  ``snap_scale=1`` gives the paper's raw term.
* **Per agent vs team.** The paper defines "the total reward for a single agent". ``r_f`` and
  ``r_t`` are properties of the whole swarm (graph-Laplacian error of all positions, distance of
  the centroid), so they are shared by all agents; ``r_o`` and ``r_s`` are evaluated on each
  UAV's own trajectory, so they are per agent. The agent reward is
  ``total_i = lambda_f r_f + lambda_t r_t + lambda_o r_o_i + lambda_s r_s_i`` (shape ``(N,)``).
  The team reward ``team_total`` is the mean of ``total_i`` over agents (so its scale does not
  grow with ``N``); every ``team_*`` entry is the mean of the corresponding per-agent entry.
* **d0 = 0.5 m** (safety margin). The penalty rate is ``exp(d0 - d)`` per second: 1 at
  ``d = d0``, ``e^0.5 ~ 1.65`` at contact (``d = 0``, distance from the UAV centre), and it falls
  by ``e`` per metre beyond, e.g. ``0.08`` at 3 m. 0.5 m is the Crazyflie's half size (0.06 m)
  plus a margin for tracking error of the low-level controller. The exponent is clipped at
  ``max_exponent`` (20, i.e. ``e^20 ~ 4.9e8``) so a point deep below ground cannot overflow.
* **Ground.** By default (``ground=False``) ``d`` is the distance to the cylinders only: a swarm
  cruising at a commanded altitude would otherwise pay a constant altitude-dependent penalty
  (``exp(0.5 - 1.5) ~ 0.37`` per second at 1.5 m) unrelated to obstacle avoidance. Ground
  contact is reported by the simulator's contacts instead. ``ground=True`` includes it.
* **Which trajectory is sampled** (``sample``):

  - ``"planned"`` (default): the short-horizon trajectory the action generates (the quintic
    segment of the motion primitive), sampled at ``0, dt, ..., T`` before it is flown; the snap
    is the polynomial's analytic fourth derivative and the target positions are the target's
    positions at those future times. This is the paper's wording ("penalizes trajectories",
    "minimum-snap formulation") and is deterministic given the action.
  - ``"flown"``: the states the simulator actually produced during the decision step, recorded
    every ``dt``; pass ``snap=None`` and the snap is estimated by fourth-order finite
    differences of the positions (``M - 4`` samples, noisy: it scales as ``dt^-4``).

  The reward maths is the same in both cases; ``sample`` records which arrays the environment
  passes and is echoed in the result.

Everything is pure NumPy and takes precomputed sampled arrays, so it does not depend on the
planner; the formation error and the signed distances can also be passed in precomputed.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Callable, Dict, Optional, Tuple, Union

import numpy as np

from gym_uav_formation.distance import signed_distance
from gym_uav_formation.formation.size import rms_radius, size_error
from gym_uav_formation.sim.obstacles import CylinderField

__all__ = [
    "RewardConfig",
    "TERMS",
    "sample_times",
    "snap_from_positions",
    "sample_trajectory",
    "formation_errors_along",
    "formation_term",
    "tracking_term",
    "obstacle_term",
    "smoothness_term",
    "rms_radius",
    "size_term",
    "compute_reward",
]

#: Names of the reward terms: eq. 8's four in its order, then the formation size (weight 0 by default).
TERMS: Tuple[str, ...] = ("r_f", "r_t", "r_o", "r_s", "r_z")

FormationErrorFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class RewardConfig:
    """Weights and sampling of the composite reward (see the module docstring for each choice).

    Attributes
    ----------
    lambda_f, lambda_t, lambda_o, lambda_s : float
        Weights of eq. 8 (paper: 1.0, 1.5, 2.0, 0.1).
    lambda_z : float
        Weight of the formation-size term ``r_z`` (not in the paper; default 0, module docstring).
    snap_scale : float
        ``s_ref`` (m s^-4, > 0): the snap is measured in units of it (module docstring); 1 = raw.
    dt : float
        Sampling step of the Riemann sums, seconds (> 0). The sampled arrays passed to
        :func:`compute_reward` must be spaced by ``dt``.
    d0 : float
        Safety margin of ``r_o``, metres.
    sample : ``"planned"`` or ``"flown"``
        Which trajectory the environment samples (module docstring).
    ground : bool
        Whether the ground plane counts as an obstacle in ``r_o``.
    max_exponent : float
        Upper clip of ``-d + d0`` inside the exponential of ``r_o``.
    cull : float or None
        Passed to :func:`gym_uav_formation.distance.signed_distance`; cylinders farther than
        this (m, horizontally) are ignored. ``None`` is exact; ``8`` changes ``r_o`` by less than
        ``exp(d0 - 8) ~ 6e-4`` per second.
    """

    lambda_f: float = 1.0
    lambda_t: float = 1.5
    lambda_o: float = 2.0
    lambda_s: float = 0.1
    lambda_z: float = 0.0
    snap_scale: float = 100.0
    dt: float = 0.1
    d0: float = 0.5
    sample: str = "planned"
    ground: bool = False
    max_exponent: float = 20.0
    cull: Optional[float] = None

    def __post_init__(self) -> None:
        if self.sample not in ("planned", "flown"):
            raise ValueError(f"sample must be 'planned' or 'flown', got {self.sample!r}")
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {self.dt}")
        for name in ("lambda_f", "lambda_t", "lambda_o", "lambda_s", "lambda_z", "d0", "max_exponent"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)}")
        if not (np.isfinite(self.snap_scale) and self.snap_scale > 0):
            raise ValueError(f"snap_scale must be a positive number of m/s^4, got {self.snap_scale}")

    @property
    def weights(self) -> Dict[str, float]:
        """``{"r_f": lambda_f, "r_t": lambda_t, "r_o": lambda_o, "r_s": lambda_s, "r_z": lambda_z}``."""
        return {"r_f": self.lambda_f, "r_t": self.lambda_t, "r_o": self.lambda_o, "r_s": self.lambda_s,
                "r_z": self.lambda_z}

    def to_dict(self) -> Dict[str, object]:
        return asdict(self)


def sample_times(duration: float, dt: float) -> np.ndarray:
    """Sample times ``0, dt, ..., floor(T/dt) dt`` (s), shape ``(floor(T/dt) + 1,)``.

    These are the paper's summation bounds ``sum_0^{T/dt}``; a relative tolerance of ``1e-9``
    keeps ``T`` itself when ``T`` is a multiple of ``dt`` up to rounding.
    """
    if not (dt > 0) or not (duration >= 0):
        raise ValueError(f"need dt > 0 and duration >= 0, got dt={dt}, duration={duration}")
    n = int(np.floor(duration / dt * (1 + 1e-9) + 1e-9))
    return np.arange(n + 1) * dt


def snap_from_positions(positions: np.ndarray, dt: float) -> np.ndarray:
    """Snap (m s^-4) by fourth-order finite differences of positions sampled every ``dt`` s.

    ``positions`` is ``(M, ...)`` with time first; returns ``(max(M - 4, 0), ...)``: sample ``k``
    estimates the snap at time ``(k + 2) dt`` (second-order accurate there).
    """
    pos = np.asarray(positions, dtype=np.float64)
    if pos.shape[0] < 5:
        return np.zeros((0,) + pos.shape[1:])
    return np.diff(pos, n=4, axis=0) / dt**4


def sample_trajectory(trajectory, dt: float, duration: Optional[float] = None) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample a planned trajectory for the ``"planned"`` reward.

    ``trajectory`` is anything with ``evaluate(t (M,), order) -> (M, N, 3)`` and a
    ``durations`` (or ``duration``) attribute ``(N,)`` in seconds, e.g.
    :class:`gym_uav_formation.planning.QuinticTrajectory`. ``duration`` (s) defaults to the
    longest segment; beyond a shorter segment's end its ``evaluate`` decides what is returned
    (the quintic holds its terminal state, with zero snap). Returns
    ``(times (M,) s, positions (M, N, 3) m, snap (M, N, 3) m s^-4)``, ``M = floor(T/dt) + 1``.
    """
    if duration is None:
        durs = getattr(trajectory, "durations", None)
        if durs is None:
            durs = getattr(trajectory, "duration")
        duration = float(np.max(np.asarray(durs, dtype=np.float64)))
    t = sample_times(duration, dt)
    return t, np.asarray(trajectory.evaluate(t, 0), dtype=np.float64), np.asarray(trajectory.evaluate(t, 4), dtype=np.float64)


def _default_formation_error() -> FormationErrorFn:
    from gym_uav_formation.formation import formation_error  # lazy: sibling module

    return formation_error


def formation_errors_along(positions: np.ndarray, template: np.ndarray, formation_error_fn: Optional[FormationErrorFn] = None) -> np.ndarray:
    """Formation error ``f`` (unitless) of each sample, ``(M,)``.

    ``positions`` ``(M, N, 3)``; ``template`` the desired formation ``(N, 3)`` or one per sample
    ``(M, N, 3)``. ``formation_error_fn(positions (..., N, 3), desired (N, 3)) -> (...)`` defaults
    to :func:`gym_uav_formation.formation.formation_error`.
    """
    pos = np.asarray(positions, dtype=np.float64)
    tpl = np.asarray(template, dtype=np.float64)
    fn = formation_error_fn or _default_formation_error()
    if tpl.ndim == 2:
        return np.asarray(fn(pos, tpl), dtype=np.float64).reshape(pos.shape[0])
    if tpl.shape != pos.shape:
        raise ValueError(f"per-sample templates must have the positions' shape {pos.shape}, got {tpl.shape}")
    return np.array([float(fn(pos[k], tpl[k])) for k in range(pos.shape[0])])


def formation_term(formation_errors: np.ndarray, dt: float) -> float:
    """``r_f = -sum_k f_k dt`` (s) from per-sample formation errors ``(M,)``."""
    return -float(np.sum(formation_errors)) * dt


def tracking_term(positions: np.ndarray, target_positions: np.ndarray, dt: float) -> float:
    """``r_t = -sum_k ||centroid_k - p0_k||^2 dt`` (m^2 s).

    ``positions`` ``(M, N, 3)`` m; ``target_positions`` ``(M, 3)`` or ``(3,)`` m.
    """
    pos = np.asarray(positions, dtype=np.float64)
    err = pos.mean(axis=1) - np.asarray(target_positions, dtype=np.float64)
    return -float(np.sum(err * err)) * dt


def obstacle_term(distances: np.ndarray, dt: float, d0: float = 0.5, max_exponent: float = 20.0) -> np.ndarray:
    """``r_o_i = -sum_k exp(min(-d_ik + d0, max_exponent)) dt`` (s), per UAV ``(N,)``.

    ``distances`` ``(M, N)`` signed distances in metres (``+inf`` = no obstacle, penalty 0).
    """
    d = np.asarray(distances, dtype=np.float64)
    return -np.exp(np.minimum(d0 - d, max_exponent)).sum(axis=0) * dt


def smoothness_term(snap: np.ndarray, dt: float, scale: float = 1.0) -> np.ndarray:
    """``r_s_i = -sum_k ||snap_ik / scale||^2 dt`` per UAV ``(N,)``; ``snap`` ``(M, N, 3)`` m s^-4.

    Unit m^2 s^-7 with ``scale = 1`` (the paper's raw term), seconds with ``scale`` in m s^-4.
    """
    s = np.asarray(snap, dtype=np.float64) / scale
    return -np.einsum("knd,knd->n", s, s) * dt


def size_term(positions: np.ndarray, template: np.ndarray, dt: float, floor: float = 1e-3) -> float:
    """``r_z = -sum_k log(R(P_k) / R(O_k))^2 dt`` (s), ``R`` = :func:`~gym_uav_formation.formation.size.rms_radius`.

    ``positions`` ``(M, N, 3)``; ``template`` ``(N, 3)`` or ``(M, N, 3)``. Both radii are floored at
    ``floor`` metres (a collapsed swarm costs ``log(floor / R(O))^2`` per second, not infinity); a
    template of one point (or coincident ones) gives 0. The integrand is
    :func:`~gym_uav_formation.formation.size.size_error`.
    """
    return -float(np.sum(size_error(positions, template, floor))) * dt


def compute_reward(
    positions: np.ndarray,
    target_positions: np.ndarray,
    snap: Optional[np.ndarray],
    template: Optional[np.ndarray],
    field: Optional[CylinderField],
    config: RewardConfig = RewardConfig(),
    *,
    formation_errors: Optional[np.ndarray] = None,
    distances: Optional[np.ndarray] = None,
    formation_error_fn: Optional[FormationErrorFn] = None,
) -> Dict[str, Union[np.ndarray, float, int, str]]:
    """Eq. 8 on one sampled trajectory segment; the result is meant for an env's ``info``.

    Parameters
    ----------
    positions : ``(M, N, 3)``
        UAV positions (m) at the ``M`` sample times (spaced by ``config.dt``).
    target_positions : ``(M, 3)`` or ``(3,)``
        Target position ``p0`` (m) at the same times.
    snap : ``(M', N, 3)`` or None
        Fourth derivative of position (m s^-4). ``None``: finite differences of ``positions``
        (:func:`snap_from_positions`, for ``sample="flown"``).
    template : ``(N, 3)`` or ``(M, N, 3)`` or None
        Desired formation (any placement; ``r_f`` reads only its shape, ``r_z`` its size). May be
        ``None`` when ``formation_errors`` is given and ``lambda_z`` is 0 (``r_z`` is then 0).
    field : CylinderField or None
        Obstacles. Ignored when ``distances`` is given.
    config : RewardConfig
    formation_errors : ``(M,)``, optional
        Precomputed ``f`` per sample (skips the formation module).
    distances : ``(M, N)``, optional
        Precomputed signed distances ``d(p_ik)`` (m).
    formation_error_fn : callable, optional
        Replacement for :func:`gym_uav_formation.formation.formation_error`.

    Returns
    -------
    dict
        ``r_f, r_t, r_o, r_s, r_z``: unweighted terms per agent ``(N,)`` (``r_f``, ``r_t``, ``r_z`` are
        the same for every agent); ``weighted_r_f`` ... ``weighted_r_z``: ``lambda * term`` ``(N,)``;
        ``total`` ``(N,)``: their sum, the agent rewards; ``team_<key>`` (float) for each of the
        above: the mean over agents (``team_total`` is the team reward); plus ``num_samples``,
        ``dt`` and ``sample``.
    """
    cfg = config
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[-1] != 3:
        raise ValueError(f"positions must be (M, N, 3), got {pos.shape}")
    m, n, _ = pos.shape
    tgt = np.asarray(target_positions, dtype=np.float64)
    if tgt.shape not in ((3,), (m, 3)):
        raise ValueError(f"target_positions must be (3,) or ({m}, 3), got {tgt.shape}")

    if template is None and cfg.lambda_z != 0.0 and n >= 2:
        raise ValueError("lambda_z scores the formation size against the template: give the template")
    if formation_errors is None:
        if template is None:
            raise ValueError("give a formation template or precomputed formation_errors")
        formation_errors = formation_errors_along(pos, template, formation_error_fn)
    f = np.asarray(formation_errors, dtype=np.float64)
    if f.shape != (m,):
        raise ValueError(f"formation_errors must be ({m},), got {f.shape}")

    if distances is None:
        distances = signed_distance(pos, field, ground=cfg.ground, cull=cfg.cull)
    d = np.asarray(distances, dtype=np.float64)
    if d.shape != (m, n):
        raise ValueError(f"distances must be ({m}, {n}), got {d.shape}")

    s = snap_from_positions(pos, cfg.dt) if snap is None else np.asarray(snap, dtype=np.float64)
    if s.ndim != 3 or s.shape[1:] != (n, 3):
        raise ValueError(f"snap must be (M', {n}, 3), got {s.shape}")

    terms = {
        "r_f": np.full(n, formation_term(f, cfg.dt)),
        "r_t": np.full(n, tracking_term(pos, tgt, cfg.dt)),
        "r_o": obstacle_term(d, cfg.dt, cfg.d0, cfg.max_exponent),
        "r_s": smoothness_term(s, cfg.dt, cfg.snap_scale),
        "r_z": np.full(n, size_term(pos, template, cfg.dt) if template is not None and n >= 2 else 0.0),
    }
    out: Dict[str, Union[np.ndarray, float, int, str]] = dict(terms)
    w = cfg.weights
    total = np.zeros(n)
    for key in TERMS:
        weighted = w[key] * terms[key]
        out["weighted_" + key] = weighted
        total = total + weighted
    out["total"] = total
    for key in list(out):
        out["team_" + key] = float(np.mean(out[key])) if n else 0.0
    out["num_samples"] = m
    out["dt"] = cfg.dt
    out["sample"] = cfg.sample
    return out
