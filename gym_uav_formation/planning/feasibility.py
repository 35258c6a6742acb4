"""Dynamic feasibility of quintic references against the Crazyflie speed, acceleration and thrust limits.

Limits (:class:`~gym_uav_formation.planning.limits.DynamicLimits`, world frame):
``||v|| <= v_max`` (0.9 x the URDF ``max_speed``), ``||a|| <= a_max`` and
``mass * ||a + g e3|| <= thrust_max`` (0.8 x the URDF ``max_thrust``; ``a_max = thrust_max/mass - g``
by default, so any direction respects the thrust bound), optionally a tilt bound.

Duration rule and time scaling (:func:`make_feasible_trajectory`, all steps vectorized over UAVs):

1. The planner works against limits shrunk by ``sample_margin`` (1 %), a cushion for peaks that
   fall between its ``n_samples`` check points (the polynomial peaks are smooth, so the miss is
   far below 1 %; the tests re-check with 1500-3000 points against the unshrunk limits).
2. Boundary clipping: terminal ``v_T`` / ``a_T`` are scaled down (direction kept) into the
   limits.  The *initial* ``v0`` / ``a0`` are the UAV's measured state; where they already exceed
   the limits no duration can help, so they are clipped the same way and the reference starts
   from the clipped state (position stays continuous; the tracking controller absorbs the
   velocity/acceleration step).  ``info["initial_clipped"]`` flags these UAVs.
3. Nominal duration ``T0`` (the *timing rule*, parameter ``timing``), with ``D = ||pT - p0||``:

   - ``timing="mean-speed"`` (default): the segment's mean speed is the mean of its boundary
     speeds, ``T0 = 2 D / (||v0|| + ||vT||)``. A segment that starts and ends at 1 m/s takes
     ``D / (1 m/s)``, so one 0.5 s decision moves a UAV 0.5 m whatever ``D`` is: the terminal
     velocity chooses the speed, from hover up to the limits. With collinear boundary velocities
     and zero boundary accelerations the quintic then flies exactly that mean speed (its path
     length over ``T0`` equals ``(||v0|| + ||vT||) / 2``; a test checks it by quadrature).
     Plain norms, on purpose: counting only the speeds along the chord made a turning UAV (its
     velocity across the new chord) sluggish, and IAPF then tracked at 1.8-3.0 m instead of 0.27 m
     on some validation seeds. The price: a terminal velocity *against* the displacement gives a
     short segment that must loop (the feasibility check bounds speed and thrust, not the path);
     the learned policy has to learn not to ask for that, and the shield checks the path.
   - ``timing="nominal"`` (the rule before 2026-12): ``T0 = D / (nominal_speed_frac * v_max)``,
     the cruise time at half the speed limit whatever the boundary speeds. Every decision then
     flies at about 3 m/s or more, which made every controller circle its slot.

   Both are clipped to ``[t_min, t_max]``; ``||v0|| + ||vT|| = 0`` (hover to hover) gives ``t_max``.
   The ``"nominal"`` rule is also floored at ``sqrt(REST_ACCEL_PEAK * D / a_max)``: a rest-to-rest
   quintic over ``D`` peaks at ``REST_ACCEL_PEAK * D / T^2`` in acceleration (and at ``1.875 D / T``
   in speed, below ``v_max`` whenever ``nominal_speed_frac <= 0.53``), so there a rest-to-rest
   segment is feasible at ``T0``. The mean-speed rule gets no such floor: it would slow down every
   short segment that keeps its speed (1 m/s over 0.5 m is a straight line in 0.5 s, while the
   rest-to-rest floor asks 0.61 s), and a rest-to-rest segment there has ``T0 = t_max`` anyway.
   Its feasibility is the check of step 4. (``v_max`` and ``a_max`` are the planning limits of step 1.)

4. Time scaling: ``T0`` itself is checked first (speed, acceleration, thrust and tilt sampled at
   ``n_samples`` points); most segments pass there, so most UAVs cost one check. The others get
   ``n_candidates`` longer durations ``T0 * (t_max / T0)^(k / K)``, ``k = 1..K`` (geometric), solved in chunks,
   and the **shortest feasible candidate** is kept.  A grid search is used rather than a
   closed-form scale factor because with fixed non-zero boundary velocities and accelerations the
   peaks are not monotone in ``T`` (a long segment with ``a0 != 0`` overshoots and speeds up).
5. Relaxation ladder for UAVs with no feasible candidate: level 1 halves ``v_T`` and ``a_T``,
   level 2 sets them to zero, level 3 also starts from zero acceleration (a step in the reference
   acceleration: needed e.g. when ``v0`` is at the speed limit and ``a0`` points outward, where
   every trajectory through the true initial state speeds up at once).  From any clipped
   initial velocity a rest-to-rest quintic with ``a0 = 0`` is feasible once ``T`` is long enough,
   so with the default ``t_max`` every UAV ends feasible in practice; if none still is, the
   least-violating candidate is returned and ``info["feasible"]`` is False there.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gym_uav_formation.planning.limits import DynamicLimits
from gym_uav_formation.planning.quintic import QuinticTrajectory, _as_durations, _as_states, quintic_coefficients
from gym_uav_formation.sim.crazyflie import CrazyflieParams

__all__ = ["REST_ACCEL_PEAK", "TIMINGS", "T_MAX", "T_MIN", "check_limits", "make_feasible_trajectory",
           "nominal_duration", "resolve_limits", "sampled_peaks"]

REST_ACCEL_PEAK = 10.0 / np.sqrt(3.0)
"""Peak acceleration of a rest-to-rest quintic over distance D in time T, in units of D / T^2."""


TIMINGS = ("mean-speed", "nominal")
"""The timing rules of :func:`nominal_duration` (module doc, step 3)."""

T_MIN, T_MAX = 0.5, 30.0
"""Default bounds [s] of a segment's duration (:func:`nominal_duration`, :func:`make_feasible_trajectory`)."""


def resolve_limits(params: CrazyflieParams | DynamicLimits | None = None) -> DynamicLimits:
    """``DynamicLimits`` as given, or derived with default margins from ``params`` (default Crazyflie)."""
    if isinstance(params, DynamicLimits):
        return params
    return DynamicLimits.from_params(params)


def sampled_peaks(
    coeffs: np.ndarray, durations: np.ndarray, limits: DynamicLimits, n_samples: int
) -> dict[str, np.ndarray]:
    """Peaks over ``n_samples`` uniform points of ``[0, T]`` (end points included).

    Args:
        coeffs: (..., 3, 6) quintic coefficients; durations: (...) [s].
    Returns:
        ``{"speed", "accel", "thrust", "tilt"}``, each of shape (...): max ``||v||`` [m/s],
        max ``||a||`` [m/s^2], max collective thrust [N], max tilt [rad].
    """
    if n_samples < 2:
        raise ValueError(f"n_samples must be >= 2, got {n_samples}")
    t = np.asarray(durations, dtype=float)[..., None] * np.linspace(0.0, 1.0, n_samples)  # (..., S)
    tp = t[..., None] ** np.arange(5)  # (..., S, 5)
    vel = tp @ np.swapaxes(coeffs[..., 1:] * np.arange(1.0, 6.0), -1, -2)  # (..., S, 3)
    acc = tp[..., :4] @ np.swapaxes(coeffs[..., 2:] * np.array([2.0, 6.0, 12.0, 20.0]), -1, -2)
    return {
        "speed": np.linalg.norm(vel, axis=-1).max(axis=-1),
        "accel": np.linalg.norm(acc, axis=-1).max(axis=-1),
        "thrust": limits.thrust_of(acc).max(axis=-1),
        "tilt": limits.tilt_of(acc).max(axis=-1),
    }


_CHUNK = 8  # candidate durations evaluated per vectorized batch
_RTOL = 1e-9  # floating-point slack of the comparisons (clipping to a bound lands on it up to rounding)


def _verdict(peaks: dict[str, np.ndarray], limits: DynamicLimits) -> dict[str, np.ndarray]:
    tol = 1.0 + _RTOL
    out = {
        "speed_ok": peaks["speed"] <= limits.max_speed * tol,
        "accel_ok": peaks["accel"] <= limits.max_accel * tol,
        "thrust_ok": peaks["thrust"] <= limits.max_thrust * tol,
        "tilt_ok": (
            peaks["tilt"] <= limits.max_tilt * tol if limits.max_tilt is not None else np.ones_like(peaks["tilt"], bool)
        ),
    }
    out["feasible"] = out["speed_ok"] & out["accel_ok"] & out["thrust_ok"] & out["tilt_ok"]
    return out


def _violation(peaks: dict[str, np.ndarray], limits: DynamicLimits) -> np.ndarray:
    """Largest peak-to-limit ratio (<= 1 when feasible); thrust measured as headroom above the weight."""
    weight = limits.mass * limits.gravity
    ratios = [
        peaks["speed"] / limits.max_speed,
        peaks["accel"] / limits.max_accel,
        (peaks["thrust"] - weight) / (limits.max_thrust - weight),
    ]
    if limits.max_tilt is not None:
        ratios.append(peaks["tilt"] / limits.max_tilt)
    return np.max(np.stack(ratios), axis=0)


def check_limits(
    traj: QuinticTrajectory,
    params: CrazyflieParams | DynamicLimits | None = None,
    n_samples: int = 256,
) -> dict[str, np.ndarray]:
    """Sampled peak values of ``traj`` over each ``[0, T_i]`` and per-UAV pass/fail masks.

    Args:
        traj: N trajectories.
        params: ``DynamicLimits``, or vehicle parameters from which default limits are derived.
        n_samples: uniform check points per UAV (end points included).

    Returns:
        dict of (N,) arrays: ``max_speed`` [m/s], ``max_accel`` [m/s^2], ``max_thrust`` [N],
        ``max_tilt`` [rad], and booleans ``speed_ok``, ``accel_ok``, ``thrust_ok``, ``tilt_ok``
        (always True when the tilt bound is off) and ``feasible`` (all of them).  Comparisons allow a
        relative floating-point slack of 1e-9.
    """
    limits = resolve_limits(params)
    peaks = sampled_peaks(traj.coeffs, traj.durations, limits, n_samples)
    out: dict[str, np.ndarray] = {f"max_{k}": v for k, v in peaks.items()}
    out.update(_verdict(peaks, limits))
    return out


def nominal_duration(
    displacement: np.ndarray,
    params: CrazyflieParams | DynamicLimits | None = None,
    *,
    v0: np.ndarray | None = None,
    vT: np.ndarray | None = None,
    timing: str = "mean-speed",
    nominal_speed_frac: float = 0.5,
    t_min: float = T_MIN,
    t_max: float = T_MAX,
) -> np.ndarray:
    """Nominal segment duration ``T0`` (N,) [s] of displacements (N, 3) [m] (step 3 of the module doc).

    Args:
        displacement: (N, 3) ``pT - p0`` [m].
        params: limits (or vehicle parameters): ``v_max`` of the ``"nominal"`` rule and its ``a_max`` floor.
        v0, vT: (N, 3) boundary velocities [m/s] (``timing="mean-speed"``; default zero).
        timing: ``"mean-speed"`` or ``"nominal"`` (:data:`TIMINGS`).
        nominal_speed_frac: cruise-speed fraction of ``v_max`` of the ``"nominal"`` rule.
        t_min, t_max: bounds [s].
    """
    if timing not in TIMINGS:
        raise ValueError(f"timing must be one of {TIMINGS}, got {timing!r}")
    limits = resolve_limits(params)
    dp = np.asarray(displacement, dtype=float)
    dist = np.linalg.norm(dp, axis=-1)
    if timing == "nominal":
        rule = np.maximum(dist / (nominal_speed_frac * limits.max_speed), np.sqrt(REST_ACCEL_PEAK * dist / limits.max_accel))
    else:
        speed = np.zeros(dist.shape)
        for v in (v0, vT):
            if v is not None:
                speed = speed + np.linalg.norm(np.asarray(v, dtype=float), axis=-1)
        rule = np.where(speed > 0, 2.0 * dist / np.where(speed > 0, speed, 1.0), np.inf)
    return np.minimum(np.maximum(float(t_min), rule), max(float(t_max), float(t_min)))


def make_feasible_trajectory(
    p0: np.ndarray,
    v0: np.ndarray,
    a0: np.ndarray,
    pT: np.ndarray,
    vT: np.ndarray,
    aT: np.ndarray,
    params: CrazyflieParams | DynamicLimits | None = None,
    *,
    duration: np.ndarray | float | None = None,
    timing: str = "mean-speed",
    nominal_speed_frac: float = 0.5,
    t_min: float = T_MIN,
    t_max: float = T_MAX,
    n_candidates: int = 32,
    n_samples: int = 64,
    sample_margin: float = 0.01,
    return_info: bool = False,
) -> QuinticTrajectory | tuple[QuinticTrajectory, dict[str, Any]]:
    """Quintic references from (N, 3) boundary states that respect the dynamic limits (see module doc).

    Args:
        p0, v0, a0: (N, 3) initial position [m], velocity [m/s], acceleration [m/s^2], world frame.
        pT, vT, aT: (N, 3) requested terminal position, velocity, acceleration, world frame
            (``pT`` is absolute: the UAV position plus the primitive offset).
        params: ``DynamicLimits`` or vehicle parameters (default: packaged Crazyflie, default margins).
        duration: optional nominal duration ``T0`` [s], scalar or (N,), replacing the timing rule.
        timing: the timing rule of ``T0`` (module doc, step 3): ``"mean-speed"`` (default) or ``"nominal"``.
        nominal_speed_frac: cruise-speed fraction of ``v_max`` of the ``"nominal"`` rule.
        t_min, t_max: bounds of the duration [s].
        n_candidates: durations tried after ``T0`` per UAV and relaxation level (geometric up to ``t_max``).
        n_samples: check points per candidate.
        sample_margin: relative shrink of the limits used while planning.
        return_info: also return a dict of (N,) diagnostics.

    Returns:
        The trajectory; with ``return_info`` also ``info`` with ``feasible`` (bool), ``duration_nominal``
        [s], ``level`` (0 requested terminal state, 1 halved, 2 zero terminal v/a, 3 also a0 = 0),
        ``initial_clipped`` / ``terminal_clipped`` (bool), ``violation`` (max peak/limit ratio).
    """
    n, s = _as_states(None, p0=p0, v0=v0, a0=a0, pT=pT, vT=vT, aT=aT)
    limits = resolve_limits(params)
    if timing not in TIMINGS:
        raise ValueError(f"timing must be one of {TIMINGS}, got {timing!r}")
    if not (0.0 < nominal_speed_frac <= 1.0):
        raise ValueError(f"nominal_speed_frac must be in (0, 1], got {nominal_speed_frac!r}")
    if not (0.0 < t_min <= t_max) or not np.isfinite(t_max):
        raise ValueError(f"need 0 < t_min <= t_max < inf, got t_min={t_min!r}, t_max={t_max!r}")
    if n_candidates < 1:
        raise ValueError(f"n_candidates must be >= 1, got {n_candidates}")
    if not (0.0 <= sample_margin < 1.0):
        raise ValueError(f"sample_margin must be in [0, 1), got {sample_margin!r}")
    inner = limits.shrunk(1.0 - sample_margin)

    p0_, pT_ = s["p0"], s["pT"]
    v0_, a0_ = inner.clip_velocity(s["v0"]), inner.clip_acceleration(s["a0"])
    vT_, aT_ = inner.clip_velocity(s["vT"]), inner.clip_acceleration(s["aT"])
    initial_clipped = np.any(v0_ != s["v0"], axis=1) | np.any(a0_ != s["a0"], axis=1)
    terminal_clipped = np.any(vT_ != s["vT"], axis=1) | np.any(aT_ != s["aT"], axis=1)

    if duration is None:
        T0 = nominal_duration(pT_ - p0_, inner, v0=v0_, vT=vT_, timing=timing,
                              nominal_speed_frac=nominal_speed_frac, t_min=t_min, t_max=t_max)
    else:
        T0 = np.minimum(np.maximum(t_min, _as_durations(duration, n)), t_max)
    frac = np.arange(1, n_candidates + 1) / n_candidates
    # T0 first on its own (most segments pass there), then the geometric ladder up to t_max
    cand = np.concatenate([T0[:, None], T0[:, None] * (t_max / T0[:, None]) ** frac], axis=1)  # (N, 1 + K)
    chunks = [(0, 1)] + [(k, min(k + _CHUNK, n_candidates + 1)) for k in range(1, n_candidates + 1, _CHUNK)]

    levels = [(1.0, True), (0.5, True), (0.0, True), (0.0, False)]  # (terminal scale, keep a0)
    chosen_T = T0.copy()
    chosen_level = np.full(n, len(levels) - 1)
    feasible = np.zeros(n, bool)
    violation = np.full(n, np.inf)
    final = {"vT": vT_.copy(), "aT": aT_.copy(), "a0": a0_.copy()}
    todo = np.arange(n)
    for level, (scale, keep_a0) in enumerate(levels):
        if todo.size == 0:
            break
        a0_l = a0_[todo] if keep_a0 else np.zeros((todo.size, 3))
        vT_l, aT_l = scale * vT_[todo], scale * aT_[todo]
        # candidates in chunks, shortest first: most UAVs stop in the first chunk
        found = np.zeros(todo.size, bool)
        best_T = cand[todo, 0].copy()
        best_v = np.full(todo.size, np.inf)
        for k0, k1 in chunks:
            rows = np.flatnonzero(~found)
            if rows.size == 0:
                break
            T = cand[todo[rows], k0:k1]  # (r, k)
            c = quintic_coefficients(
                p0_[todo[rows], None], v0_[todo[rows], None], a0_l[rows, None],
                pT_[todo[rows], None], vT_l[rows, None], aT_l[rows, None], T,
            )
            peaks = sampled_peaks(c, T, inner, n_samples)
            ok = _verdict(peaks, inner)["feasible"]  # (r, k)
            viol = _violation(peaks, inner)
            hit = ok.any(axis=1)
            k = np.where(hit, np.argmax(ok, axis=1), np.argmin(viol, axis=1))
            r = np.arange(rows.size)
            better = hit | (viol[r, k] < best_v[rows])
            best_T[rows[better]] = T[r, k][better]
            best_v[rows[better]] = viol[r, k][better]
            found[rows] = hit
        # keep the least-violating fallback seen so far for UAVs that stay infeasible
        improve = found | (best_v < violation[todo])
        upd = todo[improve]
        chosen_T[upd] = best_T[improve]
        chosen_level[upd] = level
        violation[upd] = best_v[improve]
        feasible[upd] = found[improve]
        final["vT"][upd], final["aT"][upd], final["a0"][upd] = vT_l[improve], aT_l[improve], a0_l[improve]
        todo = todo[~found]

    traj = QuinticTrajectory(
        quintic_coefficients(p0_, v0_, final["a0"], pT_, final["vT"], final["aT"], chosen_T), chosen_T
    )
    if not return_info:
        return traj
    info = {
        "feasible": feasible,
        "duration_nominal": T0,
        "level": chosen_level,
        "initial_clipped": initial_clipped,
        "terminal_clipped": terminal_clipped,
        "violation": violation,
    }
    return traj, info
