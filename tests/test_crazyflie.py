import xml.etree.ElementTree as ET

import numpy as np
import pytest

from gym_uav_formation.assets import urdf_path
from gym_uav_formation.sim.crazyflie import GRAVITY, load_crazyflie


def test_public_parameters():
    p = load_crazyflie()
    assert p.mass == pytest.approx(0.027)
    assert p.arm == pytest.approx(0.0397)
    np.testing.assert_allclose(p.inertia, [1.4e-5, 1.4e-5, 2.17e-5])
    assert p.kf == pytest.approx(3.16e-10) and p.km == pytest.approx(7.94e-12)
    assert p.thrust2weight == pytest.approx(2.25)
    assert p.prop_radius == pytest.approx(0.0231)
    np.testing.assert_allclose(p.drag_coeff, [9.1785e-7, 9.1785e-7, 10.311e-7])
    assert p.max_speed == pytest.approx(30 / 3.6)
    # FACTS.md: hover about 14,470 rpm and max about 21,700 rpm
    assert p.hover_rpm == pytest.approx(14470, rel=2e-3)
    assert p.max_rpm == pytest.approx(21700, rel=2e-3)
    assert 4 * p.kf * p.hover_rpm**2 == pytest.approx(p.mass * GRAVITY)


def test_collision_shape_covers_airframe():
    p = load_crazyflie()
    assert p.collision_radius >= p.arm + p.prop_radius
    np.testing.assert_allclose(np.linalg.norm(p.rotor_xy, axis=1), p.arm)


def test_mixer_physics():
    p = load_crazyflie()
    # equal speeds: pure thrust, no torque
    w = np.full(4, p.hover_rpm)
    wrench = p.mixer @ w**2
    assert wrench[0] == pytest.approx(p.weight)
    np.testing.assert_allclose(wrench[1:], 0, atol=1e-15)
    # one rotor alone: torque = r x F plus the yaw reaction against its spin
    for k in range(4):
        w2 = np.zeros(4)
        w2[k] = 1e8
        F = np.array([0, 0, p.kf * 1e8])
        r = np.array([*p.rotor_xy[k], 0.0])
        expected = np.cross(r, F) + np.array([0, 0, -p.rotor_spin[k] * p.km * 1e8])
        np.testing.assert_allclose((p.mixer @ w2)[1:], expected, rtol=1e-12)
    assert np.linalg.matrix_rank(p.mixer) == 4


def test_read_by_name_not_position(tmp_path):
    """Shuffling the URDF's elements and attributes changes nothing."""
    tree = ET.parse(urdf_path())
    root = tree.getroot()
    children = list(root)
    for c in children:
        root.remove(c)
    for c in reversed(children):
        root.append(c)
    base = root.find("link[@name='base_link']")
    inertial = base.find("inertial")
    base.remove(inertial)
    base.append(inertial)
    out = tmp_path / "shuffled.urdf"
    tree.write(out)
    a, b = load_crazyflie(), load_crazyflie(out)
    for name in ("mass", "arm", "kf", "km", "thrust2weight", "max_speed", "prop_radius", "collision_radius"):
        assert getattr(a, name) == getattr(b, name)
    np.testing.assert_array_equal(a.mixer, b.mixer)


def test_missing_parameter_is_named(tmp_path):
    tree = ET.parse(urdf_path())
    del tree.getroot().find("properties").attrib["kf"]
    out = tmp_path / "broken.urdf"
    tree.write(out)
    with pytest.raises(ValueError, match="kf"):
        load_crazyflie(out)
