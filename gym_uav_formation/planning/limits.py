"""Dynamic limits of one quadrotor, derived from :class:`~gym_uav_formation.sim.crazyflie.CrazyflieParams`.

All limits are magnitudes in the world frame (z up), SI units:

* speed          ``||v|| <= max_speed``                      [m/s]
* acceleration   ``||a|| <= max_accel``                      [m/s^2]
* thrust         ``mass * ||a + g e3|| <= max_thrust``        [N]
* tilt (opt.)    ``angle(a + g e3, e3) <= max_tilt``         [rad]

``max_speed`` is ``speed_margin * params.max_speed`` and ``max_thrust`` is
``thrust_margin * params.max_thrust``.  Unless given explicitly, ``max_accel`` is the largest
acceleration norm that respects the thrust limit in *every* direction,
``max_thrust / mass - g`` (the worst case is straight up): with the Crazyflie
(thrust-to-weight 2.25) and the default margin 0.8 this is 0.8 g = 7.85 m/s^2.  The 20 % of
rotor authority held back is left to the attitude loop and to disturbance rejection.
Nothing is hard-coded: every number comes from the URDF-derived parameters.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from gym_uav_formation.sim.crazyflie import GRAVITY, CrazyflieParams, load_crazyflie

__all__ = ["DynamicLimits", "default_params"]


@functools.lru_cache(maxsize=1)
def default_params() -> CrazyflieParams:
    """The packaged Crazyflie parameters (parsed once, then cached)."""
    return load_crazyflie()


@dataclass(frozen=True)
class DynamicLimits:
    """Magnitude limits a reference trajectory must respect (world frame, SI units).

    Attributes:
        mass: vehicle mass [kg].
        max_speed: bound on ``||v||`` [m/s].
        max_accel: bound on ``||a||`` [m/s^2].
        max_thrust: bound on ``mass * ||a + g e3||`` [N] (collective thrust needed to follow ``a``).
        max_tilt: bound on the angle between the thrust direction ``a + g e3`` and world up [rad];
            ``None`` disables the tilt check.
        gravity: gravitational acceleration [m/s^2].
    """

    mass: float
    max_speed: float
    max_accel: float
    max_thrust: float
    max_tilt: float | None = None
    gravity: float = GRAVITY

    def __post_init__(self) -> None:
        for name in ("mass", "max_speed", "max_accel", "max_thrust", "gravity"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"DynamicLimits.{name} must be finite and > 0, got {value!r}")
        if self.max_thrust <= self.mass * self.gravity:
            raise ValueError(
                f"DynamicLimits.max_thrust={self.max_thrust:.4g} N cannot even hover "
                f"(weight {self.mass * self.gravity:.4g} N)"
            )
        if self.max_tilt is not None and not (0.0 < self.max_tilt <= np.pi):
            raise ValueError(f"DynamicLimits.max_tilt must be in (0, pi] rad or None, got {self.max_tilt!r}")

    @classmethod
    def from_params(
        cls,
        params: CrazyflieParams | None = None,
        *,
        speed_margin: float = 0.9,
        thrust_margin: float = 0.8,
        max_accel: float | None = None,
        max_tilt_deg: float | None = None,
    ) -> "DynamicLimits":
        """Limits of the vehicle described by ``params`` (default: the packaged Crazyflie).

        Args:
            params: vehicle parameters; ``None`` loads the packaged ``cf2x.urdf``.
            speed_margin: fraction of ``params.max_speed`` allowed, in (0, 1].
            thrust_margin: fraction of ``params.max_thrust`` allowed, in (0, 1].
            max_accel: explicit acceleration bound [m/s^2]; default ``max_thrust / mass - g``.
            max_tilt_deg: optional tilt bound [deg]; ``None`` disables it.
        """
        params = default_params() if params is None else params
        for name, value in (("speed_margin", speed_margin), ("thrust_margin", thrust_margin)):
            if not (0.0 < value <= 1.0):
                raise ValueError(f"{name} must be in (0, 1], got {value!r}")
        thrust = thrust_margin * params.max_thrust
        if thrust <= params.weight:
            raise ValueError(
                f"thrust_margin={thrust_margin} leaves {thrust:.4g} N, below the weight {params.weight:.4g} N"
            )
        accel = thrust / params.mass - GRAVITY if max_accel is None else float(max_accel)
        return cls(
            mass=params.mass,
            max_speed=speed_margin * params.max_speed,
            max_accel=accel,
            max_thrust=thrust,
            max_tilt=None if max_tilt_deg is None else float(np.deg2rad(max_tilt_deg)),
            gravity=GRAVITY,
        )

    def shrunk(self, factor: float) -> "DynamicLimits":
        """A copy with every bound scaled toward the hover point by ``factor`` in (0, 1].

        Speed and acceleration bounds are multiplied by ``factor``; the thrust bound keeps the
        weight and scales the headroom above it; the tilt bound is multiplied by ``factor``.
        """
        weight = self.mass * self.gravity
        return DynamicLimits(
            mass=self.mass,
            max_speed=self.max_speed * factor,
            max_accel=self.max_accel * factor,
            max_thrust=weight + (self.max_thrust - weight) * factor,
            max_tilt=None if self.max_tilt is None else self.max_tilt * factor,
            gravity=self.gravity,
        )

    def thrust_of(self, accel: np.ndarray) -> np.ndarray:
        """Collective thrust [N] needed for world accelerations ``accel`` (..., 3) -> (...)."""
        accel = np.asarray(accel, dtype=float)
        lift = accel.copy()
        lift[..., 2] += self.gravity
        return self.mass * np.linalg.norm(lift, axis=-1)

    def tilt_of(self, accel: np.ndarray) -> np.ndarray:
        """Tilt [rad] of the thrust direction ``a + g e3`` from world up, (..., 3) -> (...)."""
        accel = np.asarray(accel, dtype=float)
        lift = accel.copy()
        lift[..., 2] += self.gravity
        norm = np.linalg.norm(lift, axis=-1)
        cos = np.divide(lift[..., 2], norm, out=np.ones_like(norm), where=norm > 0)
        return np.arccos(np.clip(cos, -1.0, 1.0))

    def accel_ok(self, accel: np.ndarray) -> np.ndarray:
        """Boolean (...) mask: acceleration (..., 3) respects the accel, thrust and tilt bounds."""
        accel = np.asarray(accel, dtype=float)
        ok = np.linalg.norm(accel, axis=-1) <= self.max_accel
        ok &= self.thrust_of(accel) <= self.max_thrust
        if self.max_tilt is not None:
            ok &= self.tilt_of(accel) <= self.max_tilt
        return ok

    def clip_velocity(self, vel: np.ndarray) -> np.ndarray:
        """Scale each velocity (..., 3) down (keeping its direction) so that ``||v|| <= max_speed``."""
        vel = np.asarray(vel, dtype=float)
        norm = np.linalg.norm(vel, axis=-1, keepdims=True)
        scale = np.minimum(1.0, self.max_speed / np.maximum(norm, 1e-300))
        return vel * scale

    def clip_acceleration(self, accel: np.ndarray, iterations: int = 48) -> np.ndarray:
        """Scale each acceleration (..., 3) down, keeping its direction, to satisfy :meth:`accel_ok`.

        The feasible scalings ``s`` of ``s * a`` form an interval ``[0, s*]`` (the norm and the
        tilt grow monotonically with ``s``, the thrust is convex in ``s`` and feasible at 0), so a
        vectorized bisection finds ``s*``; the result is always feasible.
        """
        accel = np.asarray(accel, dtype=float)
        norm = np.linalg.norm(accel, axis=-1)
        top = np.minimum(1.0, self.max_accel / np.maximum(norm, 1e-300))
        done = self.accel_ok(accel * top[..., None])
        lo = np.where(done, top, 0.0)  # always feasible
        hi = top
        if not np.all(done):
            for _ in range(iterations):
                mid = 0.5 * (lo + hi)
                good = self.accel_ok(accel * mid[..., None])
                lo = np.where(~done & good, mid, lo)
                hi = np.where(~done & ~good, mid, hi)
        return accel * lo[..., None]
