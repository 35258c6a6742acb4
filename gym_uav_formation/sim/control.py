"""Cascaded geometric controller (Lee, Leok and McClamroch, CDC 2010) for a whole swarm at once.

Position loop: a PID on position with velocity and acceleration feed-forward gives the
desired force; its direction and the reference yaw give the desired attitude. Attitude loop:
the SO(3) error ``e_R = vee(R_d^T R - R^T R_d) / 2`` with inertia-scaled PD gains gives the
body torque. The mixer in the URDF parameters turns ``[thrust, torque]`` into four rotor
speeds, clipped to ``[0, max_rpm]``.

Gains are tuned for the Crazyflie 2.x at the default 48 Hz control rate (zero-order hold).
Attitude gains are natural frequencies: ``kR = w_n^2``, ``kw = 2 zeta w_n`` with w_n = 20 rad/s,
zeta = 0.9, which the sampled loop keeps well damped (discrete poles |z| ~ 0.6 at 48 Hz).
The position loop runs at w_n ~ 4.5 rad/s, roughly 5x slower than the attitude loop.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gym_uav_formation.sim.crazyflie import GRAVITY, CrazyflieParams
from gym_uav_formation.sim.rotations import cross, quat_to_rotmat, rotation_from_thrust_yaw, vee

E3 = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class ControlGains:
    """Controller gains; units in brackets apply per axis (x, y, z)."""

    kp: tuple[float, float, float] = (20.0, 20.0, 20.0)  # [1/s^2] position
    kv: tuple[float, float, float] = (8.0, 8.0, 8.0)  # [1/s] velocity
    ki: tuple[float, float, float] = (2.0, 2.0, 4.0)  # [1/s^3] position integral
    i_limit: float = 1.0  # [m/s^2] clamp on the integral term (anti wind-up)
    i_zone: float = 0.2  # [m] integrate only while the axis error is smaller (no wind-up on large steps)
    kR: tuple[float, float, float] = (400.0, 400.0, 100.0)  # [1/s^2] attitude, times inertia
    kw: tuple[float, float, float] = (36.0, 36.0, 18.0)  # [1/s] body rate, times inertia
    max_tilt_deg: float = 35.0  # limit on the commanded tilt
    max_acc: float = 10.0  # [m/s^2] limit on the commanded horizontal acceleration


@dataclass
class SwarmController:
    """Stateful only through the integral term; call :meth:`reset` between episodes."""

    params: CrazyflieParams
    num_uavs: int
    dt: float
    gains: ControlGains = field(default_factory=ControlGains)

    def __post_init__(self) -> None:
        self._kp, self._kv, self._ki = (np.asarray(v, dtype=np.float64) for v in (self.gains.kp, self.gains.kv, self.gains.ki))
        self._kR = np.asarray(self.gains.kR) * self.params.inertia
        self._kw = np.asarray(self.gains.kw) * self.params.inertia
        self._mixer_inv = np.linalg.inv(self.params.mixer)
        self._tan_tilt = np.tan(np.deg2rad(self.gains.max_tilt_deg))
        self._max_up = self.params.thrust2weight * GRAVITY * 0.95 - GRAVITY
        self._max_rpm_sq = self.params.max_rpm ** 2
        self._inertia = np.asarray(self.params.inertia)
        self.reset()

    def reset(self) -> None:
        self._integral = np.zeros((self.num_uavs, 3))

    def desired_acceleration(self, pos, vel, ref_pos, ref_vel, ref_acc) -> np.ndarray:
        """PID + feed-forward, then the tilt, thrust and horizontal limits: (N, 3) [m/s^2]."""
        e_p = ref_pos - pos
        gate = np.abs(e_p) < self.gains.i_zone
        lim = self.gains.i_limit  # np.minimum/maximum: np.clip costs several us per call
        self._integral = np.minimum(np.maximum(self._integral + gate * self._ki * e_p * self.dt, -lim), lim)
        acc = self._kp * e_p + self._kv * (ref_vel - vel) + ref_acc + self._integral
        # vertical: keep some thrust, never ask for more than the motors give
        acc[:, 2] = np.minimum(np.maximum(acc[:, 2], -0.7 * GRAVITY), self._max_up)
        horiz = np.sqrt(acc[:, 0] ** 2 + acc[:, 1] ** 2)
        limit = np.minimum(self.gains.max_acc, self._tan_tilt * (acc[:, 2] + GRAVITY))
        scale = np.where(horiz > limit, limit / np.maximum(horiz, 1e-12), 1.0)
        acc[:, :2] *= scale[:, None]
        return acc

    def __call__(self, pos, quat, vel, angvel, ref_pos, ref_vel, ref_acc, ref_yaw) -> np.ndarray:
        """All arrays (N, ...) in the world frame; returns rotor speeds (N, 4) [rpm].

        ``angvel`` is the world-frame angular velocity as PyBullet reports it.
        """
        R = quat_to_rotmat(quat)
        acc = self.desired_acceleration(pos, vel, ref_pos, ref_vel, ref_acc)
        force = self.params.mass * (acc + GRAVITY * E3)
        R_d = rotation_from_thrust_yaw(force, ref_yaw)
        thrust = np.sum(force * R[:, :, 2], axis=1)
        E = R_d.transpose(0, 2, 1) @ R
        e_R = 0.5 * vee(E - E.transpose(0, 2, 1))  # R^T R_d is the transpose of R_d^T R
        w_body = (angvel[:, None, :] @ R)[:, 0]
        wrench = np.empty((len(thrust), 4))
        wrench[:, 0] = np.maximum(thrust, 0.0)
        wrench[:, 1:] = -self._kR * e_R - self._kw * w_body + cross(w_body, self._inertia * w_body)
        rpm_sq = wrench @ self._mixer_inv.T
        return np.sqrt(np.minimum(np.maximum(rpm_sq, 0.0), self._max_rpm_sq))


def body_wrench(params: CrazyflieParams, rpm: np.ndarray) -> np.ndarray:
    """Rotor speeds (N, 4) [rpm] -> body-frame ``[thrust, tau_x, tau_y, tau_z]`` (N, 4).

    Each rotor gives thrust ``kf w^2`` along body z at its arm position and a yaw reaction
    ``km w^2`` against its spin; summing them is exact for a rigid body.
    """
    return (rpm * rpm) @ params.mixer.T
