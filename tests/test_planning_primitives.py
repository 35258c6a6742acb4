"""Motion primitive library (eq. 3) and the 9-number refinement."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gym_uav_formation.planning import (
    ACTION_DIM,
    DynamicLimits,
    PrimitiveLibrary,
    RefinementBounds,
    heading_rotation,
    primitive_endpoints,
    refine_primitives,
)
from gym_uav_formation.sim.crazyflie import load_crazyflie

LIB = PrimitiveLibrary()
PARAMS = load_crazyflie()


def rz(psi: float) -> np.ndarray:
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_default_grid_matches_paper():
    assert (LIB.n_azimuth, LIB.n_elevation, LIB.n_primitives, LIB.radius) == (5, 3, 15, 5.0)
    assert LIB.frame == "heading"
    np.testing.assert_allclose(np.rad2deg(LIB.azimuths), [-60, -30, 0, 30, 60])
    np.testing.assert_allclose(np.rad2deg(LIB.elevations), [-20, 0, 20])
    q = LIB.local_endpoints()
    assert q.shape == (15, 3)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 5.0)


def test_eq3_and_index_convention():
    idx = np.arange(15)
    q = primitive_endpoints(idx, np.zeros(15))
    for m_phi in range(5):
        for m_theta in range(3):
            k = m_phi * 3 + m_theta
            th, ph = LIB.elevations[m_theta], LIB.azimuths[m_phi]
            expect = 5.0 * np.array([np.cos(th) * np.cos(ph), np.cos(th) * np.sin(ph), np.sin(th)])
            np.testing.assert_allclose(q[k], expect, atol=1e-12)
            assert LIB.index_of(m_phi, m_theta) == k
            assert tuple(int(x[0]) for x in LIB.grid_of(k)) == (m_phi, m_theta)
    np.testing.assert_allclose(q[7], [5.0, 0.0, 0.0], atol=1e-12)  # straight ahead, level
    assert q[0, 1] < 0 and q[0, 2] < 0  # lowest index: right-hand side, below


def test_heading_frame_rotates_world_frame_does_not():
    idx = np.array([0, 4, 7, 14])
    psi = np.array([0.3, -2.0, np.pi, 1.0])
    q0 = LIB.endpoints(idx, np.zeros(4))
    q = LIB.endpoints(idx, psi)
    for i in range(4):
        np.testing.assert_allclose(q[i], rz(psi[i]) @ q0[i], atol=1e-12)
    world = dataclasses.replace(LIB, frame="world")
    np.testing.assert_allclose(world.endpoints(idx, psi), q0, atol=1e-12)
    np.testing.assert_allclose(world.endpoints(idx, None), q0, atol=1e-12)
    np.testing.assert_allclose(LIB.endpoints(idx, 0.5), LIB.endpoints(idx, np.full(4, 0.5)))


def test_custom_grid_and_single_sample():
    lib = PrimitiveLibrary(n_azimuth=7, n_elevation=1, radius=3.0, azimuth_range_deg=(-90, 90),
                           elevation_range_deg=(-10, 30))
    assert lib.n_primitives == 7
    np.testing.assert_allclose(np.rad2deg(lib.elevations), [10.0])
    np.testing.assert_allclose(np.linalg.norm(lib.local_endpoints(), axis=1), 3.0)


@pytest.mark.parametrize(
    "kwargs",
    [dict(n_azimuth=0), dict(n_elevation=-1), dict(radius=0.0), dict(radius=np.nan),
     dict(azimuth_range_deg=(10, -10)), dict(elevation_range_deg=(-100, 0)), dict(frame="body")],
)
def test_library_validation(kwargs):
    with pytest.raises(ValueError):
        PrimitiveLibrary(**kwargs)


@pytest.mark.parametrize("index", [[15], [-1], [1.5], [np.nan], [[1, 2]], ["a"]])
def test_bad_index_raises(index):
    with pytest.raises(ValueError):
        LIB.endpoints(np.array(index), 0.0)


def test_integral_float_index_accepted():
    np.testing.assert_allclose(LIB.endpoints(np.array([7.0]), 0.0), LIB.endpoints(np.array([7]), 0.0))


def test_heading_required_and_finite():
    with pytest.raises(ValueError, match="heading"):
        LIB.endpoints([1, 2], None)
    with pytest.raises(ValueError, match="NaN"):
        LIB.endpoints([1, 2], [0.0, np.nan])
    with pytest.raises(ValueError, match="shape"):
        LIB.endpoints([1, 2], [0.0, 1.0, 2.0])


def test_bounds_defaults_follow_params_and_library():
    b = RefinementBounds.from_params(PARAMS, LIB)
    lim = DynamicLimits.from_params(PARAMS)
    assert b.delta_d == pytest.approx(4.5)  # d' in [0.5, 9.5] m: short segments reach a nearby stop
    assert np.rad2deg(b.delta_phi) == pytest.approx(15.0)
    assert np.rad2deg(b.delta_theta) == pytest.approx(10.0)
    assert b.max_speed == pytest.approx(lim.max_speed)  # hover up to the speed limit
    assert b.max_accel == pytest.approx(0.5 * lim.max_accel)
    fast = dataclasses.replace(PARAMS, max_speed=2 * PARAMS.max_speed)
    assert RefinementBounds.from_params(fast, LIB).max_speed == pytest.approx(2 * b.max_speed)
    with pytest.raises(ValueError):
        RefinementBounds.from_params(PARAMS, LIB, delta_d_frac=1.0)


def test_zero_refinement_is_the_primitive():
    idx = np.arange(15)
    psi = np.linspace(-3, 3, 15)
    term = refine_primitives(idx, np.zeros((15, ACTION_DIM)), psi)
    np.testing.assert_allclose(term.offset, primitive_endpoints(idx, psi), atol=1e-12)
    assert np.all(term.velocity == 0) and np.all(term.acceleration == 0)


def test_extreme_refinement_values():
    b = RefinementBounds.from_params(PARAMS, LIB)
    u = np.zeros((2, 9))
    u[0, :3] = [1, 1, 1]
    u[1, :3] = [-1, -1, -1]
    u[:, 3:] = 1.0
    term = refine_primitives([14, 0], u, 0.0)
    np.testing.assert_allclose(term.distance, [9.5, 0.5])
    np.testing.assert_allclose(np.rad2deg(term.elevation), [30.0, -30.0])
    np.testing.assert_allclose(np.rad2deg(term.azimuth), [75.0, -75.0])
    np.testing.assert_allclose(np.linalg.norm(term.velocity, axis=1), b.max_speed)
    np.testing.assert_allclose(np.linalg.norm(term.acceleration, axis=1), b.max_accel)
    np.testing.assert_allclose(term.velocity[0], b.max_speed * np.ones(3) / np.sqrt(3))


def test_neighbouring_cells_meet():
    u_hi, u_lo = np.zeros((1, 9)), np.zeros((1, 9))
    u_hi[0, 2], u_lo[0, 2] = 1.0, -1.0
    for m_phi in range(4):
        a = refine_primitives([LIB.index_of(m_phi, 1)], u_hi, 0.0).azimuth
        b = refine_primitives([LIB.index_of(m_phi + 1, 1)], u_lo, 0.0).azimuth
        np.testing.assert_allclose(a, b, atol=1e-12)


def test_terminal_velocity_in_heading_frame():
    u = np.zeros((3, 9))
    u[:, 3] = 1.0  # forward
    u[:, 8] = 1.0  # up
    psi = np.array([0.0, np.pi / 2, -np.pi / 4])
    term = refine_primitives([7, 7, 7], u, psi)
    b = RefinementBounds.from_params()
    for i in range(3):
        np.testing.assert_allclose(term.velocity[i], b.max_speed * np.array([np.cos(psi[i]), np.sin(psi[i]), 0]),
                                   atol=1e-12)
        np.testing.assert_allclose(term.acceleration[i], [0, 0, b.max_accel], atol=1e-12)
        # the terminal velocity points along the offset of the straight-ahead primitive
        assert np.dot(term.velocity[i], term.offset[i]) == pytest.approx(b.max_speed * 5.0)
    world = dataclasses.replace(LIB, frame="world")
    np.testing.assert_allclose(refine_primitives([7] * 3, u, psi, library=world).velocity[:, 0], b.max_speed)


def test_action_validation():
    good = np.zeros((2, 9))
    with pytest.raises(ValueError, match="shape"):
        refine_primitives([1, 2], np.zeros((2, 8)), 0.0)
    bad = good.copy()
    bad[1, 4] = 1.5
    with pytest.raises(ValueError, match=r"out of \[-1, 1\].*component 4"):
        refine_primitives([1, 2], bad, 0.0)
    clipped = refine_primitives([1, 2], bad, 0.0, clip=True)
    ref = good.copy()
    ref[1, 4] = 1.0
    np.testing.assert_allclose(clipped.velocity, refine_primitives([1, 2], ref, 0.0).velocity)
    for value in (np.nan, np.inf, -np.inf):
        bad = good.copy()
        bad[0, 0] = value
        for clip in (False, True):
            with pytest.raises(ValueError, match="NaN or inf"):
                refine_primitives([1, 2], bad, 0.0, clip=clip)
    # a single UAV may pass a flat (9,) action
    assert refine_primitives([3], np.zeros(9), 0.0).offset.shape == (1, 3)


@settings(max_examples=60, deadline=None)
@given(
    idx=arrays(np.int64, 6, elements=st.integers(0, 14)),
    u=arrays(np.float64, (6, 9), elements=st.floats(-1, 1)),
    psi=arrays(np.float64, 6, elements=st.floats(-10, 10)),
)
def test_refinement_property(idx, u, psi):
    b = RefinementBounds.from_params()
    term = refine_primitives(idx, u, psi)
    elev0, azim0 = LIB.angles(idx)
    assert np.all(term.distance >= LIB.radius - b.delta_d - 1e-12) and np.all(term.distance > 0)
    assert np.all(term.distance <= LIB.radius + b.delta_d + 1e-12)
    assert np.all(np.abs(term.elevation - elev0) <= b.delta_theta + 1e-12)
    assert np.all(np.abs(term.azimuth - azim0) <= b.delta_phi + 1e-12)
    np.testing.assert_allclose(np.linalg.norm(term.offset, axis=1), term.distance)
    assert np.all(np.linalg.norm(term.velocity, axis=1) <= b.max_speed * (1 + 1e-12))
    assert np.all(np.linalg.norm(term.acceleration, axis=1) <= b.max_accel * (1 + 1e-12))
    # heading equivariance: rotating the heading rotates every output
    t0 = refine_primitives(idx, u, np.zeros(6))
    for name in ("offset", "velocity", "acceleration"):
        np.testing.assert_allclose(getattr(term, name), heading_rotation(getattr(t0, name), psi), atol=1e-9)
