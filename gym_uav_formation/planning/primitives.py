"""Motion primitive library (paper sec. III.C, eq. 3) and its continuous refinement.

Library
-------
A fixed planning radius ``d`` and an ``M_phi x M_theta`` grid of directions in spherical
coordinates, ``phi`` = azimuth (about +z, counter-clockwise seen from above, 0 = straight ahead)
and ``theta`` = elevation (0 = horizontal, positive = up).  Primitive ``(m_phi, m_theta)`` ends at

    q = d * (cos(theta) cos(phi), cos(theta) sin(phi), sin(theta))            (eq. 3)

relative to the UAV.  Both angle sets are uniform and include their end points
(default ``5 x 3``: azimuth -60, -30, 0, 30, 60 deg; elevation -20, 0, 20 deg; ``d = 5`` m).
With a single sample the angle is the middle of its range.

Indexing: ``index = m_phi * M_theta + m_theta`` (azimuth-major), ``m_phi`` in ``[0, M_phi)``
counts from the most negative azimuth (right-hand side) and ``m_theta`` in ``[0, M_theta)``
from the lowest elevation.  With the defaults, index 7 is straight ahead and level.

Frames
------
``frame="heading"`` (default): the angles and the refined terminal velocity / acceleration are
expressed in the UAV's *heading frame* -- x along the heading yaw ``psi`` (one per UAV, rad,
counter-clockwise from world +x), y to its left, z = world up (no roll or pitch) -- and rotated
to the world frame by ``Rz(psi)``.  The same action therefore means the same manoeuvre whatever
the UAV's yaw, which is what lets one shared policy generalize.  ``frame="world"``: the angles
are taken in the world frame and ``heading`` is ignored (it may be ``None``).
Every output of this module is in the **world frame**, relative to the UAV position.

Refinement (9 numbers)
----------------------
A normalized action ``u`` in ``[-1, 1]^9``, laid out as
``[dd, dtheta, dphi, vx, vy, vz, ax, ay, az]``, maps to

* distance   ``d' = d + u0 * delta_d``          (``delta_d = 0.9 d``: ``d'`` in [0.5, 9.5] m)
* elevation  ``theta' = theta_m + u1 * delta_theta`` (default: half the elevation spacing, 10 deg)
* azimuth    ``phi' = phi_n + u2 * delta_phi``       (default: half the azimuth spacing, 15 deg)
* terminal velocity ``v_T = v_max_T * u[3:6]``, then norm-clipped to ``||v_T|| <= v_max_T``,
  ``v_max_T = DynamicLimits.max_speed`` (7.5 m/s for the Crazyflie)
* terminal acceleration ``a_T = a_max_T * u[6:9]``, norm-clipped to ``||a_T|| <= a_max_T``,
  ``a_max_T = 0.5 * DynamicLimits.max_accel`` (3.92 m/s^2)

Why these ranges: under the mean-speed timing rule of :mod:`gym_uav_formation.planning.feasibility`
the terminal speed sets the segment's speed (a segment from 1 m/s to 1 m/s flies at 1 m/s), so
``v_T`` spans hover to the speed limit, and ``d'`` reaches down to 0.5 m so that a UAV can also
stop on a point close by. (Until 2026-12 the ranges were ``d'`` in [2.5, 7.5] m and
``||v_T|| <= 0.5 v_max``, under a rule that flew every segment at about half the speed limit.)

With half-spacing angle offsets the refined directions of neighbouring primitives just meet, so
the library covers azimuth [-75, 75] deg and elevation [-30, 30] deg continuously.  The terminal
velocity and acceleration components are given in the same frame as the angles (heading frame by
default) and rotated to the world frame.  All bounds are parameters of :class:`RefinementBounds`.

Validation: NaN or infinite actions, headings or indices always raise ``ValueError``; finite
actions outside ``[-1, 1]`` raise unless ``clip=True`` (then they are clipped).  Indices must be
integers (or integral floats) in ``[0, M_phi * M_theta)``.  The refined elevation is clamped to
[-90, 90] deg.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from gym_uav_formation.planning.limits import DynamicLimits
from gym_uav_formation.sim.crazyflie import CrazyflieParams

__all__ = [
    "ACTION_DIM",
    "Frame",
    "PrimitiveLibrary",
    "RefinementBounds",
    "TerminalState",
    "primitive_endpoints",
    "refine_primitives",
    "heading_rotation",
]

ACTION_DIM = 9
"""Length of the continuous refinement: ``[dd, dtheta, dphi, vx, vy, vz, ax, ay, az]``."""

Frame = Literal["heading", "world"]


def heading_rotation(vectors: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Rotate heading-frame vectors (N, 3) by yaw ``heading`` (N,) [rad] about world z -> (N, 3)."""
    c, s = np.cos(heading), np.sin(heading)
    out = np.empty_like(vectors, dtype=float)
    out[:, 0] = c * vectors[:, 0] - s * vectors[:, 1]
    out[:, 1] = s * vectors[:, 0] + c * vectors[:, 1]
    out[:, 2] = vectors[:, 2]
    return out


def _spherical(distance: np.ndarray, elevation: np.ndarray, azimuth: np.ndarray) -> np.ndarray:
    """Eq. 3: (N,) distance [m], elevation, azimuth [rad] -> (N, 3) offsets."""
    ce = np.cos(elevation)
    return np.stack(
        [distance * ce * np.cos(azimuth), distance * ce * np.sin(azimuth), distance * np.sin(elevation)],
        axis=-1,
    )


def _uniform(n: int, lo: float, hi: float) -> np.ndarray:
    return np.array([0.5 * (lo + hi)]) if n == 1 else np.linspace(lo, hi, n)


@dataclass(frozen=True)
class PrimitiveLibrary:
    """Grid of ``n_azimuth x n_elevation`` primitive directions at planning radius ``radius``.

    Attributes:
        n_azimuth: ``M_phi``, number of azimuth samples (>= 1).
        n_elevation: ``M_theta``, number of elevation samples (>= 1).
        radius: planning radius ``d`` [m] (> 0).
        azimuth_range_deg: (min, max) azimuth [deg], end points included, within (-180, 180].
        elevation_range_deg: (min, max) elevation [deg], end points included, within [-90, 90].
        frame: ``"heading"`` (angles relative to each UAV's heading yaw) or ``"world"``.
    """

    n_azimuth: int = 5
    n_elevation: int = 3
    radius: float = 5.0
    azimuth_range_deg: tuple[float, float] = (-60.0, 60.0)
    elevation_range_deg: tuple[float, float] = (-20.0, 20.0)
    frame: Frame = "heading"

    def __post_init__(self) -> None:
        if int(self.n_azimuth) != self.n_azimuth or self.n_azimuth < 1:
            raise ValueError(f"n_azimuth must be a positive integer, got {self.n_azimuth!r}")
        if int(self.n_elevation) != self.n_elevation or self.n_elevation < 1:
            raise ValueError(f"n_elevation must be a positive integer, got {self.n_elevation!r}")
        if not np.isfinite(self.radius) or self.radius <= 0:
            raise ValueError(f"radius must be finite and > 0, got {self.radius!r}")
        a0, a1 = self.azimuth_range_deg
        if not (np.isfinite(a0) and np.isfinite(a1) and -180.0 <= a0 <= a1 <= 180.0 and a1 - a0 < 360.0):
            raise ValueError(f"azimuth_range_deg must be finite with -180 <= min <= max <= 180, got {(a0, a1)}")
        e0, e1 = self.elevation_range_deg
        if not (np.isfinite(e0) and np.isfinite(e1) and -90.0 <= e0 <= e1 <= 90.0):
            raise ValueError(f"elevation_range_deg must be finite with -90 <= min <= max <= 90, got {(e0, e1)}")
        if self.frame not in ("heading", "world"):
            raise ValueError(f"frame must be 'heading' or 'world', got {self.frame!r}")

    # ------------------------------------------------------------------ grid
    @property
    def n_primitives(self) -> int:
        """``M_phi * M_theta`` (15 by default)."""
        return self.n_azimuth * self.n_elevation

    @property
    def azimuths(self) -> np.ndarray:
        """(M_phi,) azimuth samples [rad], increasing."""
        return np.deg2rad(_uniform(self.n_azimuth, *self.azimuth_range_deg))

    @property
    def elevations(self) -> np.ndarray:
        """(M_theta,) elevation samples [rad], increasing."""
        return np.deg2rad(_uniform(self.n_elevation, *self.elevation_range_deg))

    @property
    def azimuth_spacing(self) -> float:
        """Azimuth grid step [rad]; with one sample, the width of the azimuth range."""
        lo, hi = np.deg2rad(self.azimuth_range_deg)
        return float((hi - lo) / max(self.n_azimuth - 1, 1))

    @property
    def elevation_spacing(self) -> float:
        """Elevation grid step [rad]; with one sample, the width of the elevation range."""
        lo, hi = np.deg2rad(self.elevation_range_deg)
        return float((hi - lo) / max(self.n_elevation - 1, 1))

    def index_of(self, m_phi: np.ndarray | int, m_theta: np.ndarray | int) -> np.ndarray:
        """Flat index ``m_phi * M_theta + m_theta`` of grid cells."""
        return np.asarray(m_phi) * self.n_elevation + np.asarray(m_theta)

    def grid_of(self, index: np.ndarray | int) -> tuple[np.ndarray, np.ndarray]:
        """Inverse of :meth:`index_of`: ``(m_phi, m_theta)`` of flat indices (validated)."""
        idx = self.validate_index(index)
        return idx // self.n_elevation, idx % self.n_elevation

    def angles(self, index: np.ndarray | int) -> tuple[np.ndarray, np.ndarray]:
        """``(elevation, azimuth)`` [rad] of primitives ``index`` (N,), each (N,), in the primitive frame."""
        m_phi, m_theta = self.grid_of(index)
        return self.elevations[m_theta], self.azimuths[m_phi]

    def local_endpoints(self) -> np.ndarray:
        """(K, 3) endpoints q_mn of all K primitives in the primitive frame (heading frame or world)."""
        idx = np.arange(self.n_primitives)
        elev, azim = self.angles(idx)
        return _spherical(np.full(self.n_primitives, self.radius), elev, azim)

    # ------------------------------------------------------------ validation
    def validate_index(self, index: np.ndarray | int) -> np.ndarray:
        """Return ``index`` as a 1-D int64 array, raising ``ValueError`` if any entry is invalid."""
        arr = np.atleast_1d(np.asarray(index))
        if arr.ndim != 1:
            raise ValueError(f"primitive index must be a scalar or 1-D (N,), got shape {arr.shape}")
        if arr.dtype == bool or not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
            raise ValueError(f"primitive index must be integer, got dtype {arr.dtype}")
        if np.issubdtype(arr.dtype, np.floating):
            if not np.all(np.isfinite(arr)):
                raise ValueError("primitive index contains NaN or inf")
            if np.any(arr != np.round(arr)):
                raise ValueError("primitive index must be integral (round it first)")
        arr = arr.astype(np.int64)
        if arr.size and (arr.min() < 0 or arr.max() >= self.n_primitives):
            raise ValueError(
                f"primitive index out of range [0, {self.n_primitives}): min {arr.min()}, max {arr.max()}"
            )
        return arr

    def _heading(self, heading: np.ndarray | float | None, n: int) -> np.ndarray | None:
        if self.frame == "world":
            return None
        if heading is None:
            raise ValueError("frame='heading' needs a heading yaw per UAV (got None)")
        h = np.asarray(heading, dtype=float)
        if h.ndim == 0:
            h = np.full(n, float(h))
        if h.shape != (n,):
            raise ValueError(f"heading must be a scalar or shape ({n},), got {h.shape}")
        if not np.all(np.isfinite(h)):
            raise ValueError("heading contains NaN or inf")
        return h

    def to_world(self, vectors: np.ndarray, heading: np.ndarray | float | None) -> np.ndarray:
        """Rotate primitive-frame vectors (N, 3) to the world frame (identity for ``frame='world'``)."""
        vectors = np.asarray(vectors, dtype=float)
        h = self._heading(heading, vectors.shape[0])
        return vectors.copy() if h is None else heading_rotation(vectors, h)

    # ------------------------------------------------------------- endpoints
    def endpoints(self, index: np.ndarray | int, heading: np.ndarray | float | None = None) -> np.ndarray:
        """Eq. 3 offsets q_mn of primitives ``index`` (N,), rotated to the world frame -> (N, 3) [m].

        ``heading`` (N,) or scalar [rad] is required for ``frame='heading'`` and ignored for ``'world'``.
        """
        idx = self.validate_index(index)
        elev, azim = self.angles(idx)
        local = _spherical(np.full(idx.shape, self.radius), elev, azim)
        return self.to_world(local, heading)


@dataclass(frozen=True)
class RefinementBounds:
    """Physical bounds of the 9-number refinement (each maps from ``[-1, 1]``).

    Attributes:
        delta_d: max ``|dd|`` [m]; must be < the library radius so the distance stays > 0.
        delta_theta: max ``|dtheta|`` [rad].
        delta_phi: max ``|dphi|`` [rad].
        max_speed: ``v_max_T``, bound on ``||v_T||`` [m/s].
        max_accel: ``a_max_T``, bound on ``||a_T||`` [m/s^2].
    """

    delta_d: float
    delta_theta: float
    delta_phi: float
    max_speed: float
    max_accel: float

    def __post_init__(self) -> None:
        for name in ("delta_d", "delta_theta", "delta_phi", "max_speed", "max_accel"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"RefinementBounds.{name} must be finite and >= 0, got {value!r}")

    @classmethod
    def from_params(
        cls,
        params: CrazyflieParams | None = None,
        library: PrimitiveLibrary | None = None,
        *,
        limits: DynamicLimits | None = None,
        delta_d_frac: float = 0.9,
        angle_frac: float = 0.5,
        speed_frac: float = 1.0,
        accel_frac: float = 0.5,
    ) -> "RefinementBounds":
        """Default bounds, scaled from the library and the vehicle limits.

        Args:
            params: vehicle parameters (default: packaged Crazyflie); used when ``limits`` is None.
            library: primitive library (default ``PrimitiveLibrary()``).
            limits: dynamic limits (default ``DynamicLimits.from_params(params)``).
            delta_d_frac: ``delta_d = delta_d_frac * radius``, in [0, 1).
            angle_frac: angle offsets as a fraction of the grid spacing (0.5 = half a cell).
            speed_frac: ``v_max_T = speed_frac * limits.max_speed``, in [0, 1].
            accel_frac: ``a_max_T = accel_frac * limits.max_accel``, in [0, 1].
        """
        library = PrimitiveLibrary() if library is None else library
        limits = DynamicLimits.from_params(params) if limits is None else limits
        if not (0.0 <= delta_d_frac < 1.0):
            raise ValueError(f"delta_d_frac must be in [0, 1) to keep the distance positive, got {delta_d_frac!r}")
        if not (0.0 <= angle_frac <= 1.0):
            raise ValueError(f"angle_frac must be in [0, 1], got {angle_frac!r}")
        for name, value in (("speed_frac", speed_frac), ("accel_frac", accel_frac)):
            if not (0.0 <= value <= 1.0):
                raise ValueError(f"{name} must be in [0, 1], got {value!r}")
        return cls(
            delta_d=delta_d_frac * library.radius,
            delta_theta=angle_frac * library.elevation_spacing,
            delta_phi=angle_frac * library.azimuth_spacing,
            max_speed=speed_frac * limits.max_speed,
            max_accel=accel_frac * limits.max_accel,
        )


@dataclass(frozen=True, eq=False)
class TerminalState:
    """Terminal boundary state of refined primitives; arrays are per UAV, world frame.

    Attributes:
        offset: (N, 3) terminal position relative to the UAV, ``q'_mn`` [m].
        velocity: (N, 3) terminal velocity ``v_T`` [m/s].
        acceleration: (N, 3) terminal acceleration ``a_T`` [m/s^2].
        distance: (N,) refined distance ``d'`` [m].
        elevation: (N,) refined elevation ``theta'`` [rad] (primitive frame).
        azimuth: (N,) refined azimuth ``phi'`` [rad] (primitive frame).
    """

    offset: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    distance: np.ndarray
    elevation: np.ndarray
    azimuth: np.ndarray


def _ball(u: np.ndarray) -> np.ndarray:
    """Map box components (N, 3) in [-1, 1] into the unit ball by radial clipping."""
    norm = np.linalg.norm(u, axis=-1, keepdims=True)
    return u / np.maximum(norm, 1.0)


def _validate_action(action: np.ndarray, n: int, clip: bool) -> np.ndarray:
    arr = np.asarray(action, dtype=float)
    if arr.ndim == 1 and n == 1 and arr.shape == (ACTION_DIM,):
        arr = arr[None]
    if arr.shape != (n, ACTION_DIM):
        raise ValueError(f"refinement action must have shape ({n}, {ACTION_DIM}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(f"refinement action contains NaN or inf (first at UAV {bad[0]}, component {bad[1]})")
    if np.any(np.abs(arr) > 1.0):
        if not clip:
            bad = np.argwhere(np.abs(arr) > 1.0)[0]
            raise ValueError(
                f"refinement action out of [-1, 1] (UAV {bad[0]}, component {bad[1]}: {arr[bad[0], bad[1]]!r}); "
                "pass clip=True to clip"
            )
        arr = np.clip(arr, -1.0, 1.0)
    return arr


def refine_primitives(
    index: np.ndarray | int,
    action: np.ndarray,
    heading: np.ndarray | float | None = None,
    *,
    library: PrimitiveLibrary | None = None,
    bounds: RefinementBounds | None = None,
    clip: bool = False,
) -> TerminalState:
    """Terminal state of primitives ``index`` (N,) refined by normalized actions ``action`` (N, 9).

    Args:
        index: (N,) primitive indices (``m_phi * M_theta + m_theta``).
        action: (N, 9) in ``[-1, 1]``: ``[dd, dtheta, dphi, vx, vy, vz, ax, ay, az]``.
        heading: (N,) or scalar heading yaw [rad]; needed for ``library.frame == 'heading'``.
        library: primitive library (default ``PrimitiveLibrary()``).
        bounds: refinement bounds (default ``RefinementBounds.from_params(None, library)``).
        clip: clip finite out-of-range actions to ``[-1, 1]`` instead of raising.

    Returns:
        :class:`TerminalState` with world-frame offset (N, 3), velocity (N, 3), acceleration (N, 3).
    """
    library = PrimitiveLibrary() if library is None else library
    bounds = RefinementBounds.from_params(None, library) if bounds is None else bounds
    if bounds.delta_d >= library.radius:
        raise ValueError(f"bounds.delta_d={bounds.delta_d} must be < radius={library.radius} to keep d' > 0")
    idx = library.validate_index(index)
    u = _validate_action(action, idx.shape[0], clip)
    elev0, azim0 = library.angles(idx)
    distance = library.radius + u[:, 0] * bounds.delta_d
    elevation = np.clip(elev0 + u[:, 1] * bounds.delta_theta, -0.5 * np.pi, 0.5 * np.pi)
    azimuth = azim0 + u[:, 2] * bounds.delta_phi
    offset = _spherical(distance, elevation, azimuth)
    velocity = bounds.max_speed * _ball(u[:, 3:6])
    acceleration = bounds.max_accel * _ball(u[:, 6:9])
    h = library._heading(heading, idx.shape[0])
    if h is not None:
        offset, velocity, acceleration = (heading_rotation(x, h) for x in (offset, velocity, acceleration))
    return TerminalState(
        offset=offset,
        velocity=velocity,
        acceleration=acceleration,
        distance=distance,
        elevation=elevation,
        azimuth=azimuth,
    )


def primitive_endpoints(
    index: np.ndarray | int,
    heading: np.ndarray | float | None = None,
    library: PrimitiveLibrary | None = None,
) -> np.ndarray:
    """Eq. 3 offsets q_mn (N, 3) [m, world frame] of primitives ``index`` (N,) for UAVs with yaw ``heading`` (N,).

    Uses the default 5 x 3 heading-frame library unless ``library`` is given.
    """
    library = PrimitiveLibrary() if library is None else library
    return library.endpoints(index, heading)
