"""The local planner's size term: a pure scaling of the live swarm toward the template's RMS radius."""

from __future__ import annotations

import numpy as np
import pytest

from gym_uav_formation.baselines.sensor_planner import LocalPlannerController, scale_velocity, tether_velocity
from gym_uav_formation.formation.laplacian import formation_error_and_gradient

RNG = np.random.default_rng(7)
TEMPLATE = np.array([[2.0, 0, 0], [1.0, 1.7, 0], [-1.0, 1.7, 0], [-2.0, 0, 0], [-1.0, -1.7, 0], [1.0, -1.7, 0]])


def _rms(x: np.ndarray) -> float:
    rel = x - x.mean(axis=0)
    return float(np.sqrt(np.mean(np.sum(rel * rel, axis=1))))


def test_the_radius_relaxes_at_the_gain_and_nothing_else_moves():
    """Along the flow dp/dt = scale_velocity, dR/dt = gain (R_template - R) (finite difference), the
    centroid is still and the shape, so the Laplacian formation error, is unchanged."""
    pos = 3.0 * TEMPLATE @ np.linalg.qr(RNG.normal(size=(3, 3)))[0].T + RNG.normal(size=(6, 3)) * 0.3 + [40.0, 2.0, 1.5]
    live = np.ones(6, bool)
    gain, dt = 0.7, 1e-6
    vel = scale_velocity(pos, live, TEMPLATE, gain)
    np.testing.assert_allclose(vel.sum(axis=0), 0.0, atol=1e-12)  # centroid still
    rate = (_rms(pos + dt * vel) - _rms(pos)) / dt
    assert rate == pytest.approx(gain * (_rms(TEMPLATE) - _rms(pos)), rel=1e-5)
    assert rate < 0  # three times the template's size: it shrinks
    err0 = formation_error_and_gradient(pos, TEMPLATE)[0]
    err1 = formation_error_and_gradient(pos + 0.05 * vel, TEMPLATE)[0]
    assert err1 == pytest.approx(err0, rel=1e-9, abs=1e-12)


def test_zero_at_the_template_size_and_for_the_dead():
    pos = TEMPLATE * 0.5 + [10.0, 0.0, 2.0]
    live = np.array([1, 1, 1, 1, 0, 1], bool)
    vel = scale_velocity(pos, live, TEMPLATE, 1.0)
    np.testing.assert_array_equal(vel[4], 0.0)
    assert np.all(np.einsum("ij,ij->i", vel[live], pos[live] - pos[live].mean(axis=0)) > 0)  # too small: outward
    sized = TEMPLATE[live] - TEMPLATE[live].mean(axis=0) + 5.0
    np.testing.assert_allclose(scale_velocity(sized, np.ones(5, bool), TEMPLATE[live], 1.0), 0.0, atol=1e-12)
    np.testing.assert_array_equal(scale_velocity(pos, np.eye(6, dtype=bool)[0], TEMPLATE, 1.0), 0.0)  # one alive
    np.testing.assert_array_equal(scale_velocity(np.ones((6, 3)), np.ones(6, bool), TEMPLATE, 1.0), 0.0)  # coincident


def test_scale_gain_is_checked():
    with pytest.raises(ValueError, match="scale_gain"):
        LocalPlannerController(scale_gain=-0.1)
    with pytest.raises(ValueError, match="scale_gain"):
        LocalPlannerController(scale_gain=float("nan"))


def test_the_tether_pulls_only_beyond_its_radius():
    """A UAV farther than ``radius`` from the target is pulled straight at it, at ``gain`` times the
    excess distance; the others, and the dead, feel nothing."""
    target = np.array([50.0, 1.0, 1.5])
    offsets = np.array([[1.0, 0, 0], [0, -3.9, 0], [10.0, 6.0, 3.0], [0, 0, -5.0], [-20.0, 0, 0], [8.0, 0, 0]])
    pos = target - offsets  # offsets: target minus position, as obs["self"][3:6] (before the heading rotation)
    live = np.array([1, 1, 1, 1, 1, 0], bool)
    vel = tether_velocity(pos, live, target, radius=4.0, gain=0.5)
    np.testing.assert_array_equal(vel[[0, 1, 5]], 0.0)  # inside the radius, or dead
    for i in (2, 3, 4):
        d = np.linalg.norm(offsets[i])
        np.testing.assert_allclose(vel[i], 0.5 * (d - 4.0) * offsets[i] / d, rtol=1e-12)
    # a step along it closes the distance at the gain's rate (finite difference)
    dt = 1e-6
    rate = (np.linalg.norm(target - (pos[2] + dt * vel[2])) - np.linalg.norm(offsets[2])) / dt
    assert rate == pytest.approx(-0.5 * (np.linalg.norm(offsets[2]) - 4.0), rel=1e-5)


def test_tether_arguments_are_checked():
    for bad in (dict(tether_gain=-1.0), dict(tether_gain=float("inf")), dict(tether_margin=-0.5)):
        with pytest.raises(ValueError, match="tether"):
            LocalPlannerController(**bad)
