"""Crazyflie 2.x parameters, read from the URDF by element and attribute name."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from gym_uav_formation.assets import urdf_path

GRAVITY = 9.81  # m/s^2


@dataclass(frozen=True)
class CrazyflieParams:
    """Physical parameters of one quadrotor. Units: SI, rotor speeds in rpm."""

    mass: float  # kg
    inertia: np.ndarray  # (3,) principal moments ixx, iyy, izz [kg m^2]
    arm: float  # m, centre to motor
    kf: float  # N / rpm^2
    km: float  # N m / rpm^2
    thrust2weight: float
    max_speed: float  # m/s
    prop_radius: float  # m
    drag_coeff: np.ndarray  # (3,) xy, xy, z [N / (rad/s) / (m/s)]
    rotor_xy: np.ndarray  # (4, 2) motor positions in the body frame [m]
    rotor_spin: np.ndarray  # (4,) +1 counter-clockwise, -1 clockwise (seen from above)
    collision_radius: float  # m, radius of the collision cylinder
    urdf: Path

    @property
    def weight(self) -> float:
        return self.mass * GRAVITY

    @property
    def hover_rpm(self) -> float:
        return float(np.sqrt(self.weight / (4.0 * self.kf)))

    @property
    def max_rpm(self) -> float:
        return float(np.sqrt(self.thrust2weight * self.weight / (4.0 * self.kf)))

    @property
    def max_thrust(self) -> float:
        """Total thrust at max rpm [N]."""
        return self.thrust2weight * self.weight

    @cached_property
    def mixer(self) -> np.ndarray:
        """(4, 4) map from squared rotor speeds [rpm^2] to [thrust, tau_x, tau_y, tau_z] in the body frame."""
        x, y = self.rotor_xy[:, 0], self.rotor_xy[:, 1]
        # thrust kf w^2 along +z at (x, y): tau = r x F = (y F, -x F, 0); a rotor spinning
        # counter-clockwise (+1) pushes the body clockwise: yaw reaction -spin * km w^2.
        return np.stack([
            np.full(4, self.kf),
            self.kf * y,
            -self.kf * x,
            -self.rotor_spin * self.km,
        ])


def _attr(element: ET.Element | None, name: str, where: str) -> float:
    if element is None or element.get(name) is None:
        raise ValueError(f"URDF is missing {where}@{name}")
    return float(element.get(name))


def load_crazyflie(path: str | Path | None = None) -> CrazyflieParams:
    """Parse a Crazyflie URDF (default: the packaged ``cf2x.urdf``)."""
    path = Path(path) if path is not None else urdf_path("cf2x.urdf")
    root = ET.parse(path).getroot()
    props = root.find("properties")
    base = root.find("link[@name='base_link']")
    if base is None:
        raise ValueError(f"{path}: no <link name='base_link'>")
    mass = _attr(base.find("inertial/mass"), "value", "base_link/inertial/mass")
    inertia_el = base.find("inertial/inertia")
    inertia = np.array([_attr(inertia_el, k, "base_link/inertial/inertia") for k in ("ixx", "iyy", "izz")])
    arm = _attr(props, "arm", "properties")
    rotors = []
    for k in range(4):
        el = root.find(f"rotor[@name='rotor{k}']")
        rotors.append((np.deg2rad(_attr(el, "angle_deg", f"rotor{k}")), _attr(el, "spin", f"rotor{k}")))
    angles = np.array([r[0] for r in rotors])
    spin = np.array([r[1] for r in rotors])
    if not np.all(np.isin(spin, (-1.0, 1.0))) or spin.sum() != 0:
        raise ValueError(f"{path}: rotor spins must be +-1 and balanced, got {spin}")
    coll = base.find("collision/geometry/cylinder")
    return CrazyflieParams(
        mass=mass,
        inertia=inertia,
        arm=arm,
        kf=_attr(props, "kf", "properties"),
        km=_attr(props, "km", "properties"),
        thrust2weight=_attr(props, "thrust2weight", "properties"),
        max_speed=_attr(props, "max_speed_kmh", "properties") / 3.6,
        prop_radius=_attr(props, "prop_radius", "properties"),
        drag_coeff=np.array([
            _attr(props, "drag_coeff_xy", "properties"),
            _attr(props, "drag_coeff_xy", "properties"),
            _attr(props, "drag_coeff_z", "properties"),
        ]),
        rotor_xy=arm * np.stack([np.cos(angles), np.sin(angles)], axis=1),
        rotor_spin=spin,
        collision_radius=_attr(coll, "radius", "base_link/collision/geometry/cylinder"),
        urdf=path,
    )
