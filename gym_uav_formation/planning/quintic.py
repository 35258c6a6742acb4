"""Quintic (fifth-order polynomial) boundary-value trajectories, vectorized over UAVs.

Each UAV ``i`` and axis ``k`` gets ``p(t) = sum_j c[i, k, j] t^j`` (``j = 0..5``, ascending powers,
``t`` in seconds from the start of the segment, positions in metres, world frame) that matches
position, velocity and acceleration at ``t = 0`` and ``t = T_i``.  The coefficients have a closed
form (:func:`quintic_coefficients`) that broadcasts over any leading dimensions, so N UAVs (or
N UAVs x K candidate durations) are solved at once without a Python loop.

Time convention of :meth:`QuinticTrajectory.evaluate`: ``t < 0`` is an error.  Past the end
(``t > T_i``) the default ``past_end="hold"`` returns the *terminal state*: position ``p(T)``,
velocity ``v(T)``, acceleration ``a(T)``, and zero jerk and snap -- the reference freezes at its
boundary values, which are within the limits by construction, instead of a polynomial that
diverges as ``t^5``.  ``past_end="extrapolate"`` continues the polynomial.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

__all__ = ["QuinticTrajectory", "quintic_coefficients", "DERIVATIVE_NAMES"]

DERIVATIVE_NAMES = ("position", "velocity", "acceleration", "jerk", "snap")
_FACTORIAL_RATIO = np.array(
    [[np.prod(np.arange(j - k + 1, j + 1)) if j >= k else 0.0 for j in range(6)] for k in range(5)], dtype=float
)  # _FACTORIAL_RATIO[k, j] = j! / (j - k)!


def quintic_coefficients(
    p0: np.ndarray,
    v0: np.ndarray,
    a0: np.ndarray,
    pT: np.ndarray,
    vT: np.ndarray,
    aT: np.ndarray,
    T: np.ndarray | float,
) -> np.ndarray:
    """Closed-form quintic coefficients for boundary states of shape (..., 3) and durations (...).

    Returns ``c`` of shape (..., 3, 6) in ascending powers of ``t``.  With ``dp = pT - p0``:
    ``c0 = p0``, ``c1 = v0``, ``c2 = a0 / 2``,
    ``c3 = (20 dp - (8 vT + 12 v0) T - (3 a0 - aT) T^2) / (2 T^3)``,
    ``c4 = (-30 dp + (14 vT + 16 v0) T + (3 a0 - 2 aT) T^2) / (2 T^4)``,
    ``c5 = (12 dp - 6 (vT + v0) T - (a0 - aT) T^2) / (2 T^5)``.
    No validation: see :meth:`QuinticTrajectory.from_boundary`.
    """
    p0, v0, a0, pT, vT, aT = (np.asarray(x, dtype=float) for x in (p0, v0, a0, pT, vT, aT))
    T = np.asarray(T, dtype=float)[..., None]
    dp = pT - p0
    c = np.empty(np.broadcast_shapes(p0.shape, v0.shape, a0.shape, pT.shape, vT.shape, aT.shape, T.shape) + (6,))
    c[..., 0] = p0
    c[..., 1] = v0
    c[..., 2] = 0.5 * a0
    c[..., 3] = (20.0 * dp - (8.0 * vT + 12.0 * v0) * T - (3.0 * a0 - aT) * T**2) / (2.0 * T**3)
    c[..., 4] = (-30.0 * dp + (14.0 * vT + 16.0 * v0) * T + (3.0 * a0 - 2.0 * aT) * T**2) / (2.0 * T**4)
    c[..., 5] = (12.0 * dp - 6.0 * (vT + v0) * T - (a0 - aT) * T**2) / (2.0 * T**5)
    return c


def _as_states(n: int | None, **arrays: np.ndarray) -> tuple[int, dict[str, np.ndarray]]:
    out = {}
    for name, value in arrays.items():
        arr = np.asarray(value, dtype=float)
        if arr.ndim == 1 and arr.shape == (3,):
            arr = arr[None]
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise ValueError(f"{name} must have shape (N, 3), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contains NaN or inf")
        out[name] = arr
    sizes = {a.shape[0] for a in out.values()} - {1}
    if n is not None:
        sizes.add(n)
    if len(sizes) > 1:
        raise ValueError(f"boundary states disagree on N: {sorted(sizes)}")
    n = sizes.pop() if sizes else 1
    return n, {k: np.broadcast_to(v, (n, 3)) for k, v in out.items()}


def _as_durations(T: np.ndarray | float, n: int) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    if T.ndim == 0:
        T = np.full(n, float(T))
    if T.shape != (n,):
        raise ValueError(f"duration T must be a scalar or shape ({n},), got {T.shape}")
    if not np.all(np.isfinite(T)) or np.any(T <= 0):
        raise ValueError("duration T must be finite and > 0")
    return T


@dataclass(frozen=True, eq=False)
class QuinticTrajectory:
    """N quintic segments in 3-D.

    Attributes:
        coeffs: (N, 3, 6) polynomial coefficients per UAV and world axis, ascending powers of ``t`` [s].
        durations: (N,) segment durations ``T`` [s], > 0.
    """

    coeffs: np.ndarray
    durations: np.ndarray

    def __post_init__(self) -> None:
        c = np.asarray(self.coeffs, dtype=float)
        T = np.asarray(self.durations, dtype=float)
        if c.ndim != 3 or c.shape[1:] != (3, 6):
            raise ValueError(f"coeffs must have shape (N, 3, 6), got {c.shape}")
        if T.shape != (c.shape[0],):
            raise ValueError(f"durations must have shape ({c.shape[0]},), got {T.shape}")
        if not np.all(np.isfinite(c)):
            raise ValueError("coeffs contain NaN or inf")
        if not np.all(np.isfinite(T)) or np.any(T <= 0):
            raise ValueError("durations must be finite and > 0")
        object.__setattr__(self, "coeffs", c)
        object.__setattr__(self, "durations", T)

    # ----------------------------------------------------------- construction
    @classmethod
    def from_boundary(
        cls,
        p0: np.ndarray,
        v0: np.ndarray,
        a0: np.ndarray,
        pT: np.ndarray,
        vT: np.ndarray,
        aT: np.ndarray,
        T: np.ndarray | float,
    ) -> "QuinticTrajectory":
        """Solve the boundary-value problem for (N, 3) states [m, m/s, m/s^2] and durations T, (N,) or scalar [s]."""
        n, s = _as_states(None, p0=p0, v0=v0, a0=a0, pT=pT, vT=vT, aT=aT)
        T = _as_durations(T, n)
        return cls(quintic_coefficients(s["p0"], s["v0"], s["a0"], s["pT"], s["vT"], s["aT"], T), T)

    # ------------------------------------------------------------- properties
    @property
    def n_uav(self) -> int:
        """Number of UAVs N."""
        return self.coeffs.shape[0]

    @property
    def end_time(self) -> float:
        """Longest duration ``max_i T_i`` [s]."""
        return float(self.durations.max())

    # ------------------------------------------------------------- evaluation
    def _times(self, t: np.ndarray | float) -> tuple[np.ndarray, bool]:
        arr = np.asarray(t, dtype=float)
        scalar = arr.ndim == 0
        if arr.ndim <= 1:
            arr = np.broadcast_to(np.atleast_1d(arr)[:, None], (np.atleast_1d(arr).shape[0], self.n_uav))
        elif arr.ndim != 2 or arr.shape[1] != self.n_uav:
            raise ValueError(f"t must be a scalar, (M,) or (M, {self.n_uav}), got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError("t contains NaN or inf")
        if np.any(arr < 0):
            raise ValueError(f"t must be >= 0 (time since the segment start), got min {arr.min()!r}")
        return arr, scalar

    def evaluate(
        self,
        t: np.ndarray | float,
        order: int = 0,
        past_end: Literal["hold", "extrapolate"] = "hold",
    ) -> np.ndarray:
        """Derivative ``order`` (0 position [m], 1 velocity [m/s], 2 acceleration [m/s^2], 3 jerk, 4 snap).

        Args:
            t: time since the segment start [s], >= 0: scalar -> (N, 3); (M,) shared by all UAVs ->
                (M, N, 3); (M, N) one column per UAV -> (M, N, 3).
            order: 0..4.
            past_end: ``"hold"`` (default): for ``t > T_i`` return the terminal position, velocity
                and acceleration and zero jerk/snap; ``"extrapolate"``: continue the polynomial.
        """
        if order not in (0, 1, 2, 3, 4):
            raise ValueError(f"order must be 0..4, got {order!r}")
        if past_end not in ("hold", "extrapolate"):
            raise ValueError(f"past_end must be 'hold' or 'extrapolate', got {past_end!r}")
        tt, scalar = self._times(t)
        te = np.minimum(tt, self.durations) if past_end == "hold" else tt
        powers = te[..., None] ** np.arange(6 - order)  # (M, N, 6 - order)
        c = self.coeffs[..., order:] * _FACTORIAL_RATIO[order, order:]  # (N, 3, 6 - order)
        out = np.einsum("mnj,naj->mna", powers, c)
        if past_end == "hold" and order >= 3:
            out = np.where((tt > self.durations)[..., None], 0.0, out)
        return out[0] if scalar else out

    def state(self, t: np.ndarray | float, past_end: Literal["hold", "extrapolate"] = "hold"):
        """``(position, velocity, acceleration)`` at ``t``; shapes as in :meth:`evaluate`."""
        return tuple(self.evaluate(t, k, past_end) for k in range(3))

    def sample(
        self,
        dt: float,
        order: int = 0,
        t_end: float | None = None,
        past_end: Literal["hold", "extrapolate"] = "hold",
    ) -> tuple[np.ndarray, np.ndarray]:
        """Sample at ``t = 0, dt, 2 dt, ...`` up to ``t_end`` (default ``max_i T_i``), end included when on the grid.

        Returns ``(times (M,), values (M, N, 3))``.  UAVs with shorter ``T_i`` follow ``past_end``.
        """
        if not np.isfinite(dt) or dt <= 0:
            raise ValueError(f"dt must be finite and > 0, got {dt!r}")
        t_end = self.end_time if t_end is None else float(t_end)
        if not np.isfinite(t_end) or t_end < 0:
            raise ValueError(f"t_end must be finite and >= 0, got {t_end!r}")
        n = int(np.floor(t_end / dt * (1.0 + 1e-12) + 1e-9)) + 1
        times = dt * np.arange(n)
        return times, self.evaluate(times, order, past_end)

    def initial_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(p0, v0, a0)``, each (N, 3)."""
        return self.state(0.0)

    def terminal_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(pT, vT, aT)``, each (N, 3)."""
        return tuple(self.evaluate(self.durations[None, :], k)[0] for k in range(3))

    # -------------------------------------------------------------- integrals
    def snap_integral(self) -> np.ndarray:
        """Closed-form ``int_0^T ||d^4 p / dt^4||^2 dt`` per UAV, (N,) [m^2 / s^7].

        With snap ``s(t) = 24 c4 + 120 c5 t`` per axis:
        ``576 c4^2 T + 2880 c4 c5 T^2 + 4800 c5^2 T^3``, summed over the axes.
        """
        c4, c5 = self.coeffs[..., 4], self.coeffs[..., 5]
        T = self.durations[:, None]
        return np.sum(576.0 * c4**2 * T + 2880.0 * c4 * c5 * T**2 + 4800.0 * c5**2 * T**3, axis=-1)

    def jerk_integral(self) -> np.ndarray:
        """Closed-form ``int_0^T ||d^3 p / dt^3||^2 dt`` per UAV, (N,) [m^2 / s^5]."""
        A, B, C = 6.0 * self.coeffs[..., 3], 24.0 * self.coeffs[..., 4], 60.0 * self.coeffs[..., 5]
        T = self.durations[:, None]
        val = A**2 * T + A * B * T**2 + (B**2 + 2 * A * C) * T**3 / 3.0 + B * C * T**4 / 2.0 + C**2 * T**5 / 5.0
        return np.sum(val, axis=-1)
