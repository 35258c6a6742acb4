"""Target motion models (pure, vectorized numpy).

Every model is a :class:`TargetMotion`: a deterministic function of time (after :meth:`~TargetMotion.reset`)
that returns the target position, velocity and acceleration in the **world frame** (x forward along the
course, z up, metres, m/s, m/s^2) with analytic derivatives -- never finite differences.

* :class:`SinusoidTarget` -- the paper's target: +x at constant speed with a lateral sinusoid.
* :class:`WaypointTarget` -- constant speed along a C2 natural cubic spline through waypoints.
* :class:`RandomSmoothTarget` -- random, C-infinity smooth course drawn at ``reset(rng)``.

Time convention: ``t`` is in seconds from the start of the episode, ``t >= 0`` (negative or non-finite
times raise ``ValueError``).  ``duration`` is the end of the course, where the environment truncates the
episode; every model stays defined (and at least C2) past it (see each class), so a caller that samples a
little past the end still gets a smooth state.

Registry: :func:`make_target` with the names in :data:`TARGET_MODELS`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, Callable

import numpy as np

from gym_uav_formation.validation import finite_float, nonnegative, positive, vec3

__all__ = [
    "TARGET_MODELS",
    "RandomSmoothTarget",
    "SinusoidTarget",
    "TargetMotion",
    "WaypointTarget",
    "make_target",
]

StateArrays = tuple[np.ndarray, np.ndarray, np.ndarray]


# ----------------------------------------------------------------------------------------------------------
# validation helpers
# ----------------------------------------------------------------------------------------------------------
def _check_rng(rng: Any) -> np.random.Generator:
    if rng is None:
        return np.random.default_rng()
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator or None, got {type(rng).__name__}")
    return rng


# ----------------------------------------------------------------------------------------------------------
# base class
# ----------------------------------------------------------------------------------------------------------
class TargetMotion(ABC):
    """Common interface of all target motion models.

    Subclasses implement :meth:`_evaluate` on a validated 1-D array of times; this class provides the
    validated scalar :meth:`state` and vectorized :meth:`states` on top of it, so both always agree.
    """

    def reset(self, rng: np.random.Generator | None = None) -> None:
        """Start a new episode.  Deterministic models ignore ``rng``; random ones redraw from it."""
        if rng is not None:
            _check_rng(rng)

    @property
    @abstractmethod
    def duration(self) -> float:
        """End of the course in seconds (the episode truncates there); ``inf`` if unbounded."""

    @property
    def start(self) -> np.ndarray:
        """Position at ``t = 0``, shape (3,), metres, world frame."""
        return self._evaluate(np.zeros(1))[0][0].copy()

    def state(self, t: float) -> StateArrays:
        """Position, velocity, acceleration at scalar time ``t >= 0`` [s]; each of shape (3,)."""
        arr = np.asarray(t)
        if arr.ndim != 0:
            raise ValueError(f"t must be a scalar, got shape {arr.shape}; use states() for arrays")
        tf = finite_float("t", t)
        if tf < 0.0:
            raise ValueError(f"t must be >= 0, got {tf}")
        pos, vel, acc = self._evaluate(np.array([tf]))
        return pos[0], vel[0], acc[0]

    def states(self, times: Any) -> StateArrays:
        """Vectorized :meth:`state`: ``times`` of shape (M,) [s] -> pos, vel, acc each of shape (M, 3)."""
        arr = np.asarray(times, dtype=float)
        if arr.ndim != 1:
            raise ValueError(f"times must be 1-D with shape (M,), got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError("times contains NaN or inf")
        if np.any(arr < 0.0):
            raise ValueError(f"times must be >= 0, got min {arr.min()}")
        return self._evaluate(arr)

    @abstractmethod
    def _evaluate(self, t: np.ndarray) -> StateArrays:
        """pos, vel, acc of shape (M, 3) for validated times ``t`` of shape (M,)."""


# ----------------------------------------------------------------------------------------------------------
# the paper's sinusoid
# ----------------------------------------------------------------------------------------------------------
class SinusoidTarget(TargetMotion):
    """The paper's target: along +x at ``speed`` with a lateral sinusoid, constant altitude.

    ``p(t) = start + (speed t, amplitude (sin(w t + phase) - sin(phase)), 0)`` with ``w = 2 pi / period``,
    so ``p(0) = start``; ``v = (speed, amplitude w cos(w t + phase), 0)``,
    ``a = (0, -amplitude w^2 sin(w t + phase), 0)``.  ``speed`` is the *forward* (x) speed; the total speed
    peaks at ``sqrt(speed^2 + (amplitude w)^2)``.  ``duration = course_length / speed`` (the course is
    measured along x); the formula simply continues past it.

    Args:
        start: position at t = 0 [m], shape (3,).
        speed: forward speed along +x [m/s], > 0.
        amplitude: lateral amplitude [m], >= 0.
        period: lateral period [s], > 0.
        phase: lateral phase at t = 0 [rad].
        course_length: course length along x [m], > 0 (``inf`` allowed: unbounded course).
    """

    def __init__(
        self,
        start: Any = (5.0, 0.0, 1.5),
        speed: float = 1.0,
        amplitude: float = 3.0,
        period: float = 25.0,
        phase: float = 0.0,
        course_length: float = 90.0,
    ) -> None:
        self._start = vec3("start", start)
        self.speed = positive("speed", speed)
        self.amplitude = nonnegative("amplitude", amplitude)
        self.period = positive("period", period)
        self.phase = finite_float("phase", phase)
        if isinstance(course_length, (int, float, np.number)) and float(course_length) == np.inf:
            self.course_length = float("inf")
        else:
            self.course_length = positive("course_length", course_length)
        self._omega = 2.0 * np.pi / self.period

    @property
    def duration(self) -> float:
        """``course_length / speed`` [s]."""
        return self.course_length / self.speed

    def _evaluate(self, t: np.ndarray) -> StateArrays:
        m = t.shape[0]
        arg = self._omega * t + self.phase
        pos = np.broadcast_to(self._start, (m, 3)).copy()
        pos[:, 0] += self.speed * t
        pos[:, 1] += self.amplitude * (np.sin(arg) - np.sin(self.phase))
        vel = np.zeros((m, 3))
        vel[:, 0] = self.speed
        vel[:, 1] = self.amplitude * self._omega * np.cos(arg)
        acc = np.zeros((m, 3))
        acc[:, 1] = -self.amplitude * self._omega**2 * np.sin(arg)
        return pos, vel, acc


# ----------------------------------------------------------------------------------------------------------
# waypoints: natural cubic spline, arc-length parameterized
# ----------------------------------------------------------------------------------------------------------
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(8)


DEFAULT_WAYPOINTS = ((5.0, 0.0, 1.5), (25.0, 8.0, 1.5), (45.0, -8.0, 2.0), (65.0, 8.0, 1.5), (90.0, 0.0, 1.5))
"""The default course of :class:`WaypointTarget` (m): a zig-zag along the field, climbing 0.5 m midway."""


class WaypointTarget(TargetMotion):
    """Constant speed along a C2 curve through the waypoints.

    Path: a **natural cubic spline** ``r(u)`` through the waypoints, one per axis, with the knots ``u_k`` at
    the cumulative chord lengths (so ``|r'(u)| ~ 1``).  Natural end conditions (``r'' = 0`` at both ends)
    make the path C2 everywhere and give zero curvature, hence zero acceleration, at the first and last
    waypoints.  A cubic spline was chosen over centripetal Catmull-Rom because Catmull-Rom is only C1
    (its acceleration jumps at every waypoint) and over per-corner blends because it passes *exactly*
    through every waypoint with curvature spread over the whole path.

    Timing: the target moves at exactly ``speed`` along the spline.  The arc length ``s(u)`` is tabulated
    with 8-point Gauss-Legendre quadrature on ``n_sub`` sub-intervals per segment, and ``u(s)`` is solved
    by safeguarded Newton iterations on the exact quadrature, so ``u(t)`` is accurate to ~1e-12 m.  Then
    ``v = speed r'/|r'|`` and ``a = speed^2 (r'' |r'|^2 - (r'.r'') r') / |r'|^4`` (speed^2 x curvature
    vector) are analytic; ``|v| = speed`` holds to rounding and ``a`` is continuous and bounded.

    ``waypoint_times[k] = s(u_k) / speed`` is when waypoint ``k`` is passed (position error ~1e-12 m);
    ``duration = path length / speed`` and ``state(duration)`` is the last waypoint.  Past ``duration``
    the target continues in a straight line along the exit tangent at ``speed`` (C2, as the exit curvature
    is zero).

    Args:
        waypoints: (K, 3) positions [m], K >= 2, consecutive waypoints distinct (> 1e-9 m apart).
            Default :data:`DEFAULT_WAYPOINTS`: a zig-zag across the paper's 100 m x 40 m field from the
            sinusoid's start ``(5, 0, 1.5)``, so ``target="waypoints"`` works without arguments.
        speed: constant path speed [m/s], > 0.
        n_sub: arc-length table sub-intervals per spline segment (accuracy/speed trade-off), >= 1.
        newton_iterations: maximum Newton iterations of the arc-length inversion, >= 1.

    Raises ``ValueError`` for bad shapes, non-finite values, fewer than 2 distinct or repeated consecutive
    waypoints, and for waypoints whose spline has a cusp (tangent speed ``|r'|`` near zero, e.g. a sharp
    reversal: add intermediate waypoints).
    """

    def __init__(
        self,
        waypoints: Any = None,
        speed: float = 1.0,
        n_sub: int = 32,
        newton_iterations: int = 8,
    ) -> None:
        wp = np.array(DEFAULT_WAYPOINTS if waypoints is None else waypoints, dtype=float)
        if wp.ndim != 2 or wp.shape[1] != 3:
            raise ValueError(f"waypoints must have shape (K, 3), got {wp.shape}")
        if not np.all(np.isfinite(wp)):
            raise ValueError("waypoints contains NaN or inf")
        if wp.shape[0] < 2:
            raise ValueError(f"waypoints needs at least 2 distinct waypoints, got {wp.shape[0]}")
        chords = np.linalg.norm(np.diff(wp, axis=0), axis=1)
        if np.all(chords <= 1e-9):
            raise ValueError("waypoints needs at least 2 distinct waypoints, all are identical")
        if np.any(chords <= 1e-9):
            k = int(np.argmax(chords <= 1e-9))
            raise ValueError(f"waypoints {k} and {k + 1} coincide; consecutive waypoints must be distinct")
        self.speed = positive("speed", speed)
        if isinstance(n_sub, bool) or int(n_sub) != n_sub or n_sub < 1:
            raise ValueError(f"n_sub must be an integer >= 1, got {n_sub!r}")
        if isinstance(newton_iterations, bool) or int(newton_iterations) != newton_iterations or newton_iterations < 1:
            raise ValueError(f"newton_iterations must be an integer >= 1, got {newton_iterations!r}")
        self.n_sub = int(n_sub)
        self.newton_iterations = int(newton_iterations)
        self._waypoints = wp
        self._knots = np.concatenate([[0.0], np.cumsum(chords)])  # (K,)
        self._coef = self._natural_spline(self._knots, wp)  # (K-1, 4, 3)

        # arc-length table on the sub-interval grid
        n_seg = wp.shape[0] - 1
        h = chords
        frac = np.arange(self.n_sub) / self.n_sub
        sub_lo = (self._knots[:-1, None] + h[:, None] * frac[None, :]).ravel()  # (n_seg * n_sub,)
        sub_hi = np.concatenate([sub_lo[1:], [self._knots[-1]]])
        self._sub_seg = np.repeat(np.arange(n_seg), self.n_sub)
        self._sub_lo = sub_lo
        self._sub_hi = sub_hi
        nodes = 0.5 * (sub_lo + sub_hi)[:, None] + 0.5 * (sub_hi - sub_lo)[:, None] * _GL_NODES[None, :]
        seg_nodes = np.broadcast_to(self._sub_seg[:, None], nodes.shape)
        d1 = self._deriv(seg_nodes.ravel(), nodes.ravel(), 1)
        speeds = np.linalg.norm(d1, axis=1).reshape(nodes.shape)
        lengths = 0.5 * (sub_hi - sub_lo) * (speeds @ _GL_WEIGHTS)
        self._sub_s = np.concatenate([[0.0], np.cumsum(lengths)])  # (n_sub_total + 1,)
        d1_knots = self._deriv(self._sub_seg, sub_lo, 1)
        min_tangent = min(speeds.min(), np.linalg.norm(d1_knots, axis=1).min())
        if min_tangent < 1e-3:
            raise ValueError(
                "waypoints give a spline with a cusp (tangent speed |r'| near 0, e.g. a sharp reversal); "
                "add intermediate waypoints"
            )
        self._length = float(self._sub_s[-1])
        self._waypoint_s = self._sub_s[:: self.n_sub].copy()  # s at the knots
        self._exit_tangent = self._deriv(np.array([n_seg - 1]), np.array([self._knots[-1]]), 1)[0]
        self._exit_tangent /= np.linalg.norm(self._exit_tangent)

    # --- spline ----------------------------------------------------------------------------------------
    @staticmethod
    def _natural_spline(knots: np.ndarray, wp: np.ndarray) -> np.ndarray:
        """Per-segment coefficients (K-1, 4, 3) of ``r = c0 + c1 d + c2 d^2 + c3 d^3``, ``d = u - u_k``."""
        k = wp.shape[0]
        h = np.diff(knots)
        m = np.zeros((k, 3))  # second derivatives at the knots; natural ends m_0 = m_{K-1} = 0
        if k > 2:
            slope = np.diff(wp, axis=0) / h[:, None]
            rhs = 6.0 * (slope[1:] - slope[:-1])  # (K-2, 3)
            diag = 2.0 * (h[:-1] + h[1:])  # strictly diagonally dominant tridiagonal system:
            off = h[1:-1]  # the Thomas algorithm is stable, O(K) time and memory, all 3 axes at once
            n = k - 2
            c_prime = np.zeros(n)
            d_prime = np.zeros((n, 3))
            c_prime[0] = off[0] / diag[0] if n > 1 else 0.0
            d_prime[0] = rhs[0] / diag[0]
            for i in range(1, n):
                denom = diag[i] - off[i - 1] * c_prime[i - 1]
                c_prime[i] = off[i] / denom if i < n - 1 else 0.0
                d_prime[i] = (rhs[i] - off[i - 1] * d_prime[i - 1]) / denom
            for i in range(n - 2, -1, -1):
                d_prime[i] -= c_prime[i] * d_prime[i + 1]
            m[1:-1] = d_prime
        coef = np.empty((k - 1, 4, 3))
        coef[:, 0] = wp[:-1]
        coef[:, 1] = (wp[1:] - wp[:-1]) / h[:, None] - h[:, None] * (2.0 * m[:-1] + m[1:]) / 6.0
        coef[:, 2] = 0.5 * m[:-1]
        coef[:, 3] = (m[1:] - m[:-1]) / (6.0 * h[:, None])
        return coef

    def _deriv(self, seg: np.ndarray, u: np.ndarray, order: int) -> np.ndarray:
        """``d^order r / du^order`` at parameters ``u`` (M,) on segments ``seg`` (M,) -> (M, 3)."""
        c = self._coef[seg]  # (M, 4, 3)
        d = (u - self._knots[seg])[:, None]
        if order == 0:
            return c[:, 0] + d * (c[:, 1] + d * (c[:, 2] + d * c[:, 3]))
        if order == 1:
            return c[:, 1] + d * (2.0 * c[:, 2] + 3.0 * d * c[:, 3])
        return 2.0 * c[:, 2] + 6.0 * d * c[:, 3]

    def _u_of_s(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Spline parameter and segment for arc lengths ``s`` in [0, length].

        Newton on ``s_lo + int_{u_lo}^{u} |r'| du - s`` (8-point Gauss-Legendre, exact to rounding on the
        short sub-interval), started from linear interpolation in the table and kept inside the
        sub-interval; it stops early once every residual is below 1e-13 m (quadratic convergence: about
        3 iterations).
        """
        j = np.clip(np.searchsorted(self._sub_s, s, side="right") - 1, 0, self._sub_lo.size - 1)
        lo, hi, seg = self._sub_lo[j], self._sub_hi[j], self._sub_seg[j]
        s_lo, s_hi = self._sub_s[j], self._sub_s[j + 1]
        c = self._coef[seg]  # (M, 4, 3)
        c1, c2, c3 = c[:, None, 1], 2.0 * c[:, None, 2], 3.0 * c[:, None, 3]  # (M, 1, 3)
        knot = self._knots[seg]
        u = lo + (hi - lo) * (s - s_lo) / (s_hi - s_lo)
        half_nodes = 0.5 * (1.0 + _GL_NODES)  # nodes mapped to [0, 1]
        for _ in range(self.newton_iterations):
            # columns: 8 quadrature nodes on [lo, u], then u itself (for the Newton derivative)
            pts = np.concatenate([lo[:, None] + (u - lo)[:, None] * half_nodes[None, :], u[:, None]], axis=1)
            d = (pts - knot[:, None])[:, :, None]
            sp = np.sqrt(np.sum((c1 + d * (c2 + d * c3)) ** 2, axis=2))  # (M, 9) = |r'|
            f = s_lo + 0.5 * (u - lo) * (sp[:, :-1] @ _GL_WEIGHTS) - s
            u = np.clip(u - f / sp[:, -1], lo, hi)
            if np.all(np.abs(f) < 1e-13):
                break
        return u, seg

    # --- public ----------------------------------------------------------------------------------------
    @property
    def waypoints(self) -> np.ndarray:
        """The waypoints, (K, 3) [m] (a copy)."""
        return self._waypoints.copy()

    @property
    def length(self) -> float:
        """Path (arc) length [m]."""
        return self._length

    @property
    def waypoint_times(self) -> np.ndarray:
        """Times [s] at which each waypoint is passed, (K,); first 0, last ``duration``."""
        return self._waypoint_s / self.speed

    @property
    def duration(self) -> float:
        """``length / speed`` [s]."""
        return self._length / self.speed

    def _evaluate(self, t: np.ndarray) -> StateArrays:
        s = self.speed * t
        inside = s <= self._length
        si = s[inside]
        u, seg = self._u_of_s(si)
        d1 = self._deriv(seg, u, 1)
        d2 = self._deriv(seg, u, 2)
        n2 = np.einsum("ij,ij->i", d1, d1)[:, None]
        pos = np.empty((t.size, 3))
        vel = np.empty((t.size, 3))
        acc = np.zeros((t.size, 3))
        pos[inside] = self._deriv(seg, u, 0)
        vel[inside] = self.speed * d1 / np.sqrt(n2)
        acc[inside] = self.speed**2 * (d2 * n2 - np.einsum("ij,ij->i", d1, d2)[:, None] * d1) / n2**2
        out = ~inside
        if np.any(out):
            extra = (s[out] - self._length)[:, None]
            pos[out] = self._waypoints[-1] + extra * self._exit_tangent
            vel[out] = self.speed * self._exit_tangent
        return pos, vel, acc


# ----------------------------------------------------------------------------------------------------------
# random smooth course
# ----------------------------------------------------------------------------------------------------------
class RandomSmoothTarget(TargetMotion):
    """Random smooth course along +x: sums of random low-frequency sinusoids drawn at :meth:`reset`.

    With ``n = n_components`` components per axis, angular frequencies ``w ~ U[1/(bandwidth_ratio tau),
    1/tau]`` [rad/s] (so ``tau`` is the time constant of the fastest component), uniform phases ``phi``:

    * lateral: ``y(t) = y0 + sum_i A_i (sin(w_i t + phi_i) - sin(phi_i))`` with lateral-velocity
      amplitudes ``A_i w_i ~ N(0, 2 sigma^2 / n)``, ``sigma = speed_mean tan(heading_std)``, so the RMS
      lateral velocity is ``sigma`` on average (heading RMS ~ ``heading_std`` for small angles);
    * forward: ``vx(t) = speed_mean + sum_j B_j cos(nu_j t + psi_j)``, ``B_j ~ N(0, 2 speed_std^2 / n)``,
      integrated analytically for ``x``;
    * altitude constant at ``start[2]``.

    Guarantees (enforced by deterministic rescaling of the drawn amplitudes, not by clipping, so the
    motion stays C-infinity with analytic velocity and acceleration):

    * ``sum |B_j| <= max_speed_deviation * speed_mean`` -> ``vx >= (1 - max_speed_deviation) speed_mean
      > 0``: the target always progresses forward, and the speed is at most :attr:`speed_bound`;
    * ``y(t)`` stays in ``y_bounds`` for all ``t``: the amplitudes are scaled by
      ``min(1, (y_hi - y0)/(sum|A| - S), (y0 - y_lo)/(sum|A| + S))``, ``S = sum A_i sin(phi_i)``, which
      bounds ``y0 - S + sum A_i sin(.)`` by ``y0 - S +- sum |A|``.

    ``duration`` is the first time at which ``x = start[0] + course_length`` (unique since ``vx > 0``;
    solved by safeguarded Newton at reset).  The formulas continue past it.

    Determinism: everything is drawn from the ``rng`` given to :meth:`reset` (or the constructor), in a
    fixed order; the same seed (0 included) gives identical courses.  ``rng=None`` draws fresh entropy.

    Args:
        start: position at t = 0 [m], shape (3,); ``start[1]`` must lie in ``y_bounds``.
        speed_mean: mean forward speed [m/s], > 0.
        speed_std: RMS forward-speed variation [m/s] (in expectation), >= 0.
        heading_std: nominal RMS heading [rad], in [0, pi/2).
        y_bounds: (y_lo, y_hi) lateral bounds [m], y_lo < y_hi.
        course_length: course length along x [m], > 0.
        tau: smoothness time constant [s], > 0 (fastest angular frequency 1/tau).
        bandwidth_ratio: slowest angular frequency is ``1 / (bandwidth_ratio tau)``, >= 1.
        n_components: sinusoids per axis, >= 1.
        max_speed_deviation: bound on ``|vx - speed_mean| / speed_mean``, in [0, 1).
        rng: generator for the first draw (passed to :meth:`reset`).
    """

    def __init__(
        self,
        start: Any = (5.0, 0.0, 1.5),
        speed_mean: float = 1.0,
        speed_std: float = 0.1,
        heading_std: float = 0.4,
        y_bounds: Any = (-15.0, 15.0),
        course_length: float = 90.0,
        tau: float = 5.0,
        bandwidth_ratio: float = 3.0,
        n_components: int = 3,
        max_speed_deviation: float = 0.5,
        rng: np.random.Generator | None = None,
    ) -> None:
        self._start = vec3("start", start)
        self.speed_mean = positive("speed_mean", speed_mean)
        self.speed_std = nonnegative("speed_std", speed_std)
        self.heading_std = nonnegative("heading_std", heading_std)
        if self.heading_std >= np.pi / 2:
            raise ValueError(f"heading_std must be < pi/2, got {self.heading_std}")
        yb = np.array(y_bounds, dtype=float)
        if yb.shape != (2,) or not np.all(np.isfinite(yb)) or not yb[0] < yb[1]:
            raise ValueError(f"y_bounds must be finite (y_lo, y_hi) with y_lo < y_hi, got {y_bounds!r}")
        if not yb[0] <= self._start[1] <= yb[1]:
            raise ValueError(f"start y={self._start[1]} is outside y_bounds {tuple(yb)}")
        self.y_bounds = (float(yb[0]), float(yb[1]))
        self.course_length = positive("course_length", course_length)
        self.tau = positive("tau", tau)
        self.bandwidth_ratio = finite_float("bandwidth_ratio", bandwidth_ratio)
        if self.bandwidth_ratio < 1.0:
            raise ValueError(f"bandwidth_ratio must be >= 1, got {self.bandwidth_ratio}")
        if isinstance(n_components, bool) or int(n_components) != n_components or n_components < 1:
            raise ValueError(f"n_components must be an integer >= 1, got {n_components!r}")
        self.n_components = int(n_components)
        self.max_speed_deviation = nonnegative("max_speed_deviation", max_speed_deviation)
        if self.max_speed_deviation >= 1.0:
            raise ValueError(f"max_speed_deviation must be < 1, got {self.max_speed_deviation}")
        self.reset(rng)

    def reset(self, rng: np.random.Generator | None = None) -> None:
        """Draw a new course from ``rng`` (fresh entropy if None)."""
        gen = _check_rng(rng)
        n = self.n_components
        w_hi = 1.0 / self.tau
        w_lo = w_hi / self.bandwidth_ratio
        # fixed draw order: lateral (freq, phase, amplitude), then forward (freq, phase, amplitude)
        self._wy = gen.uniform(w_lo, w_hi, n)
        self._phy = gen.uniform(0.0, 2.0 * np.pi, n)
        sigma_y = self.speed_mean * np.tan(self.heading_std)
        vy_amp = gen.standard_normal(n) * sigma_y * np.sqrt(2.0 / n)
        self._wx = gen.uniform(w_lo, w_hi, n)
        self._phx = gen.uniform(0.0, 2.0 * np.pi, n)
        vx_amp = gen.standard_normal(n) * self.speed_std * np.sqrt(2.0 / n)

        cap = self.max_speed_deviation * self.speed_mean
        total = np.abs(vx_amp).sum()
        if total > cap:
            vx_amp = vx_amp * (cap / total)
        self._bx = vx_amp  # forward-velocity amplitudes [m/s]

        ay = vy_amp / self._wy  # lateral position amplitudes [m]
        abs_sum = np.abs(ay).sum()
        shift = float(ay @ np.sin(self._phy))
        y0 = self._start[1]
        y_lo, y_hi = self.y_bounds
        scale = 1.0
        if abs_sum - shift > 0.0:
            scale = min(scale, (y_hi - y0) / (abs_sum - shift))
        if abs_sum + shift > 0.0:
            scale = min(scale, (y0 - y_lo) / (abs_sum + shift))
        self._ay = ay * scale
        self._duration = self._solve_duration()

    def _x_offset(self, t: np.ndarray) -> np.ndarray:
        ph = self._wx[None, :] * t[:, None] + self._phx[None, :]
        return self.speed_mean * t + (np.sin(ph) - np.sin(self._phx)) @ (self._bx / self._wx)

    def _solve_duration(self) -> float:
        vmin = self.speed_mean - np.abs(self._bx).sum()
        vmax = self.speed_mean + np.abs(self._bx).sum()
        lo, hi = self.course_length / vmax, self.course_length / vmin
        t = self.course_length / self.speed_mean
        for _ in range(100):
            f = self._x_offset(np.array([t]))[0] - self.course_length
            if abs(f) <= 1e-13 * self.course_length:
                break
            if f > 0.0:
                hi = t
            else:
                lo = t
            vx = self.speed_mean + float(self._bx @ np.cos(self._wx * t + self._phx))
            t_new = t - f / vx
            t = t_new if lo < t_new < hi else 0.5 * (lo + hi)
        return float(t)

    @property
    def duration(self) -> float:
        """Time [s] at which the target has advanced ``course_length`` along x."""
        return self._duration

    @property
    def speed_bound(self) -> float:
        """Analytic upper bound on the speed [m/s] of the current course."""
        vx = self.speed_mean + np.abs(self._bx).sum()
        vy = np.abs(self._ay * self._wy).sum()
        return float(np.hypot(vx, vy))

    def _evaluate(self, t: np.ndarray) -> StateArrays:
        m = t.size
        phy = self._wy[None, :] * t[:, None] + self._phy[None, :]
        phx = self._wx[None, :] * t[:, None] + self._phx[None, :]
        pos = np.broadcast_to(self._start, (m, 3)).copy()
        vel = np.zeros((m, 3))
        acc = np.zeros((m, 3))
        pos[:, 0] += self._x_offset(t)
        vel[:, 0] = self.speed_mean + np.cos(phx) @ self._bx
        acc[:, 0] = -np.sin(phx) @ (self._bx * self._wx)
        pos[:, 1] += (np.sin(phy) - np.sin(self._phy)) @ self._ay
        vel[:, 1] = np.cos(phy) @ (self._ay * self._wy)
        acc[:, 1] = -np.sin(phy) @ (self._ay * self._wy**2)
        return pos, vel, acc


# ----------------------------------------------------------------------------------------------------------
# registry
# ----------------------------------------------------------------------------------------------------------
TARGET_MODELS: dict[str, Callable[..., TargetMotion]] = {
    "sinusoid": SinusoidTarget,
    "waypoints": WaypointTarget,
    "random": RandomSmoothTarget,
}
"""Registered target models by name, used by :func:`make_target`."""


def make_target(name: str, **kwargs: Any) -> TargetMotion:
    """Build a target motion model by name (``'sinusoid'``, ``'waypoints'``, ``'random'``).

    ``kwargs`` go to the model's constructor.  Raises ``ValueError`` for an unknown name.
    """
    if not isinstance(name, str) or name not in TARGET_MODELS:
        raise ValueError(f"unknown target model {name!r}; known: {sorted(TARGET_MODELS)}")
    return TARGET_MODELS[name](**kwargs)
