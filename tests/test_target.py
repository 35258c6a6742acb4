"""Target motion models: analytic derivatives, speeds, waypoints, randomness, vectorization, errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad
from scipy.interpolate import CubicSpline

from gym_uav_formation.target import (
    TARGET_MODELS,
    RandomSmoothTarget,
    SinusoidTarget,
    TargetMotion,
    WaypointTarget,
    make_target,
)

WAYPOINTS = np.array([[5.0, 0.0, 1.5], [20.0, 6.0, 1.5], [35.0, -4.0, 2.5], [50.0, 2.0, 1.0], [70.0, 0.0, 1.5]])


def all_models() -> list[tuple[str, TargetMotion]]:
    return [
        ("sinusoid", SinusoidTarget()),
        ("sinusoid_phase", SinusoidTarget(amplitude=2.0, period=10.0, phase=0.7, speed=1.5)),
        ("waypoints", WaypointTarget(WAYPOINTS, speed=1.2)),
        ("random0", RandomSmoothTarget(rng=np.random.default_rng(0))),
        ("random7", RandomSmoothTarget(rng=np.random.default_rng(7), speed_std=0.3, heading_std=0.8)),
    ]


MODELS = all_models()
IDS = [m[0] for m in MODELS]


# --- derivatives --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name,model", MODELS, ids=IDS)
def test_velocity_and_acceleration_match_central_differences(name, model):
    h = 1e-4
    t = np.linspace(h, model.duration - h, 997)
    p_plus, v_plus, _ = model.states(t + h)
    p_minus, v_minus, _ = model.states(t - h)
    _, vel, acc = model.states(t)
    # central differences: truncation O(h^2 * jerk), rounding O(eps * |p| / h) ~ 1e-10
    np.testing.assert_allclose((p_plus - p_minus) / (2 * h), vel, atol=1e-7)
    # the spline's jerk jumps at the knots, so the second difference gets an O(h * jump) error there
    np.testing.assert_allclose((v_plus - v_minus) / (2 * h), acc, atol=1e-5)


@pytest.mark.parametrize("name,model", MODELS, ids=IDS)
def test_states_equals_loop_of_state(name, model):
    t = np.concatenate([[0.0], np.sort(np.random.default_rng(1).uniform(0, model.duration * 1.1, 40))])
    pos, vel, acc = model.states(t)
    for k, tk in enumerate(t):
        p, v, a = model.state(float(tk))
        assert p.shape == v.shape == a.shape == (3,)
        np.testing.assert_allclose(p, pos[k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(v, vel[k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(a, acc[k], rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.start, pos[0], atol=1e-12)
    empty = model.states(np.zeros(0))
    assert all(e.shape == (0, 3) for e in empty)


@pytest.mark.parametrize("name,model", MODELS, ids=IDS)
def test_smooth_past_the_end(name, model):
    """Position, velocity and acceleration are continuous across t = duration."""
    T = model.duration
    before = model.states(np.array([T - 1e-7]))
    after = model.states(np.array([T + 1e-7]))
    for b, a in zip(before, after):
        np.testing.assert_allclose(b, a, atol=1e-5)


# --- sinusoid --------------------------------------------------------------------------------------------
def test_sinusoid_matches_paper_formula():
    tgt = SinusoidTarget()
    assert tgt.duration == pytest.approx(90.0)
    np.testing.assert_array_equal(tgt.start, [5.0, 0.0, 1.5])
    t = np.linspace(0, 90, 451)
    pos, vel, acc = tgt.states(t)
    np.testing.assert_allclose(pos[:, 0], 5.0 + t, atol=1e-12)
    np.testing.assert_allclose(pos[:, 1], 3.0 * np.sin(2 * np.pi * t / 25.0), atol=1e-12)
    np.testing.assert_allclose(pos[:, 2], 1.5)
    np.testing.assert_allclose(vel[:, 0], 1.0)  # forward speed as specified
    assert np.abs(vel[:, 1]).max() == pytest.approx(3.0 * 2 * np.pi / 25.0, rel=1e-3)
    np.testing.assert_allclose(vel[:, 2], 0.0)
    np.testing.assert_allclose(acc[:, [0, 2]], 0.0)


def test_sinusoid_phase_keeps_start_and_course():
    tgt = SinusoidTarget(start=(0.0, 2.0, 1.0), speed=2.0, phase=1.3, course_length=50.0)
    np.testing.assert_allclose(tgt.start, [0.0, 2.0, 1.0], atol=1e-12)
    assert tgt.duration == pytest.approx(25.0)
    p, _, _ = tgt.state(tgt.duration)
    assert p[0] == pytest.approx(50.0)
    assert SinusoidTarget(course_length=np.inf).duration == np.inf


# --- waypoints -------------------------------------------------------------------------------------------
def test_waypoints_speed_constant_and_passed():
    tgt = WaypointTarget(WAYPOINTS, speed=1.2)
    t = np.linspace(0, tgt.duration, 5001)
    pos, vel, acc = tgt.states(t)
    np.testing.assert_allclose(np.linalg.norm(vel, axis=1), 1.2, rtol=1e-12)
    # acceleration is normal to the velocity at constant speed
    np.testing.assert_allclose(np.einsum("ij,ij->i", vel, acc), 0.0, atol=1e-10)
    assert np.isfinite(acc).all() and np.linalg.norm(acc, axis=1).max() < 1.0
    # waypoints are passed, at waypoint_times, to 1e-9 m (documented tolerance)
    wt = tgt.waypoint_times
    assert wt[0] == 0.0 and wt[-1] == pytest.approx(tgt.duration, rel=1e-15)
    assert np.all(np.diff(wt) > 0)
    p_wp, _, _ = tgt.states(wt)
    np.testing.assert_allclose(p_wp, WAYPOINTS, atol=1e-9)
    # path ends at the last waypoint at `duration`, starts at the first
    np.testing.assert_allclose(tgt.state(tgt.duration)[0], WAYPOINTS[-1], atol=1e-9)
    np.testing.assert_allclose(tgt.start, WAYPOINTS[0], atol=1e-12)
    # independent of waypoint_times: the dense samples come within half a sample spacing of every waypoint
    spacing = 1.2 * (t[1] - t[0])
    d = np.linalg.norm(pos[:, None, :] - WAYPOINTS[None], axis=2).min(axis=0)
    assert np.all(d <= 0.5 * spacing + 1e-9)


def test_waypoints_duration_is_path_length_over_speed():
    tgt = WaypointTarget(WAYPOINTS, speed=2.0)
    pos, _, _ = tgt.states(np.linspace(0, tgt.duration, 20_001))
    polyline = np.linalg.norm(np.diff(pos, axis=0), axis=1).sum()  # chord sum -> arc length from below
    assert tgt.length == pytest.approx(polyline, rel=1e-6)
    knots = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(WAYPOINTS, axis=0), axis=1))])
    dcs = CubicSpline(knots, WAYPOINTS, bc_type="natural").derivative()
    arc, _ = quad(lambda x: np.linalg.norm(dcs(x)), 0.0, knots[-1], points=knots[1:-1], epsabs=1e-12,
                  epsrel=1e-13, limit=200)
    assert tgt.length == pytest.approx(arc, rel=1e-11)
    assert tgt.duration == pytest.approx(tgt.length / 2.0, rel=1e-14)


def test_waypoints_geometry_is_the_natural_chord_length_spline():
    """Independent reference: scipy's natural CubicSpline on chord-length knots, timed by quad arc length."""
    tgt = WaypointTarget(WAYPOINTS, speed=1.0)
    knots = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(WAYPOINTS, axis=0), axis=1))])
    cs = CubicSpline(knots, WAYPOINTS, bc_type="natural")
    dcs = cs.derivative()
    u = np.random.default_rng(3).uniform(0, knots[-1], 12)
    for uk in u:
        s, _ = quad(lambda x: np.linalg.norm(dcs(x)), 0.0, uk, points=knots[1:-1], epsabs=1e-13, epsrel=1e-13,
                    limit=200)
        p, v, _ = tgt.state(s / 1.0)
        np.testing.assert_allclose(p, cs(uk), atol=1e-9)
        np.testing.assert_allclose(v, dcs(uk) / np.linalg.norm(dcs(uk)), atol=1e-9)


def test_waypoints_acceleration_continuous_at_knots_and_zero_at_ends():
    tgt = WaypointTarget(WAYPOINTS, speed=1.5)
    wt = tgt.waypoint_times
    eps = 1e-7
    for tk in wt[1:-1]:
        (_, _, a_m), (_, _, a_p) = tgt.state(tk - eps), tgt.state(tk + eps)
        np.testing.assert_allclose(a_m, a_p, atol=1e-5)
    np.testing.assert_allclose(tgt.state(0.0)[2], 0.0, atol=1e-12)
    np.testing.assert_allclose(tgt.state(tgt.duration)[2], 0.0, atol=1e-9)


def test_two_waypoints_is_a_straight_line():
    a, b = np.array([0.0, 1.0, 2.0]), np.array([3.0, 5.0, 2.0])
    tgt = WaypointTarget([a, b], speed=0.5)
    assert tgt.duration == pytest.approx(10.0)
    t = np.linspace(0, 12, 25)
    pos, vel, acc = tgt.states(t)
    direction = (b - a) / 5.0
    np.testing.assert_allclose(pos, a + 0.5 * t[:, None] * direction, atol=1e-12)
    np.testing.assert_allclose(vel, np.broadcast_to(0.5 * direction, vel.shape), atol=1e-14)
    np.testing.assert_allclose(acc, 0.0, atol=1e-14)


@settings(max_examples=15, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(2.0, 15.0), st.floats(-8.0, 8.0), st.floats(-1.0, 1.0)), min_size=1, max_size=6
    ),
    st.floats(0.3, 3.0),
)
def test_waypoints_property_forward_paths(steps, speed):
    wp = np.concatenate([[[0.0, 0.0, 1.5]], np.cumsum(np.array(steps), axis=0) + [0.0, 0.0, 1.5]])
    try:
        tgt = WaypointTarget(wp, speed=speed)
    except ValueError:
        return  # a cusp is a documented rejection
    p_wp, v_wp, _ = tgt.states(tgt.waypoint_times)
    np.testing.assert_allclose(p_wp, wp, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(v_wp, axis=1), speed, rtol=1e-12)


# --- random ----------------------------------------------------------------------------------------------
def test_random_is_deterministic_per_seed():
    t = np.linspace(0, 120, 301)
    a = RandomSmoothTarget(rng=np.random.default_rng(0)).states(t)
    b = RandomSmoothTarget(rng=np.random.default_rng(0)).states(t)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    tgt = RandomSmoothTarget(rng=np.random.default_rng(5))
    tgt.reset(np.random.default_rng(0))  # reset reproduces the seed-0 course
    for x, y in zip(a, tgt.states(t)):
        np.testing.assert_array_equal(x, y)
    c = RandomSmoothTarget(rng=np.random.default_rng(1)).states(t)
    assert not np.allclose(a[0], c[0])


def test_random_respects_bounds_over_the_course():
    lo, hi = -15.0, 15.0
    t = np.linspace(0, 1.0, 2001)
    widest = 0.0
    for seed in range(30):
        tgt = RandomSmoothTarget(rng=np.random.default_rng(seed), heading_std=1.2, speed_std=0.5)
        pos, vel, acc = tgt.states(t * tgt.duration)
        assert np.all(pos[:, 1] >= lo - 1e-9) and np.all(pos[:, 1] <= hi + 1e-9)
        speed = np.linalg.norm(vel, axis=1)
        assert np.all(speed <= tgt.speed_bound + 1e-12)
        assert np.all(vel[:, 0] >= 0.5 - 1e-12)  # (1 - max_speed_deviation) * speed_mean
        np.testing.assert_allclose(pos[:, 2], 1.5)
        np.testing.assert_allclose(pos[0], [5.0, 0.0, 1.5], atol=1e-12)
        assert pos[-1, 0] == pytest.approx(5.0 + 90.0, abs=1e-9)  # course ends at `duration`
        widest = max(widest, np.abs(pos[:, 1]).max())
    assert widest > 5.0  # the lateral motion is not trivially small


def test_random_off_center_start_stays_in_bounds():
    for seed in range(20):
        tgt = RandomSmoothTarget(start=(0.0, 9.0, 1.0), y_bounds=(-2.0, 10.0), heading_std=1.0,
                                 rng=np.random.default_rng(seed))
        y = tgt.states(np.linspace(0, 3 * tgt.duration, 3001))[0][:, 1]
        assert y.min() >= -2.0 - 1e-9 and y.max() <= 10.0 + 1e-9


def test_random_statistics_match_parameters():
    """Over many seeds the RMS lateral velocity is ~ speed_mean * tan(heading_std) (before bound scaling)."""
    heading = 0.2
    t = np.linspace(0, 400, 801)
    ms = []
    for seed in range(200):
        tgt = RandomSmoothTarget(rng=np.random.default_rng(seed), heading_std=heading, y_bounds=(-1e6, 1e6),
                                 speed_std=0.1)
        _, vel, _ = tgt.states(t)
        ms.append(np.mean(vel[:, 1] ** 2))
    assert np.sqrt(np.mean(ms)) == pytest.approx(np.tan(heading), rel=0.15)


def test_random_without_variation_is_straight():
    tgt = RandomSmoothTarget(speed_std=0.0, heading_std=0.0, speed_mean=2.0, rng=np.random.default_rng(0))
    assert tgt.duration == pytest.approx(45.0)
    pos, vel, acc = tgt.states(np.linspace(0, 45, 10))
    np.testing.assert_allclose(vel, np.broadcast_to([2.0, 0.0, 0.0], vel.shape))
    np.testing.assert_allclose(acc, 0.0)


# --- registry and errors ---------------------------------------------------------------------------------
def test_registry():
    assert set(TARGET_MODELS) == {"sinusoid", "waypoints", "random"}
    assert isinstance(make_target("sinusoid", speed=2.0), SinusoidTarget)
    assert make_target("sinusoid", speed=2.0).duration == pytest.approx(45.0)
    assert isinstance(make_target("waypoints", waypoints=WAYPOINTS), WaypointTarget)
    assert isinstance(make_target("random", rng=np.random.default_rng(0)), RandomSmoothTarget)
    with pytest.raises(ValueError, match="unknown target model"):
        make_target("circle")


def test_deterministic_models_ignore_reset_rng():
    tgt = SinusoidTarget()
    before = tgt.state(10.0)
    tgt.reset(np.random.default_rng(3))
    for x, y in zip(before, tgt.state(10.0)):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize(
    "build,match",
    [
        (lambda: SinusoidTarget(speed=0.0), "speed"),
        (lambda: SinusoidTarget(period=-1.0), "period"),
        (lambda: SinusoidTarget(amplitude=-1.0), "amplitude"),
        (lambda: SinusoidTarget(start=(0.0, 1.0)), "start"),
        (lambda: SinusoidTarget(phase=np.nan), "phase"),
        (lambda: WaypointTarget([[0.0, 0.0, 0.0]]), "at least 2"),
        (lambda: WaypointTarget([[1.0, 2.0, 3.0]] * 3), "at least 2 distinct"),
        (lambda: WaypointTarget([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), "coincide"),
        (lambda: WaypointTarget(np.zeros((3, 2))), "shape"),
        (lambda: WaypointTarget([[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0]]), "NaN"),
        (lambda: WaypointTarget(WAYPOINTS, speed=-1.0), "speed"),
        (lambda: WaypointTarget([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 0.0, 0.0]]), "cusp"),
        (lambda: RandomSmoothTarget(start=(0.0, 20.0, 1.0)), "outside y_bounds"),
        (lambda: RandomSmoothTarget(y_bounds=(5.0, -5.0)), "y_bounds"),
        (lambda: RandomSmoothTarget(tau=0.0), "tau"),
        (lambda: RandomSmoothTarget(n_components=0), "n_components"),
        (lambda: RandomSmoothTarget(heading_std=2.0), "heading_std"),
        (lambda: RandomSmoothTarget(max_speed_deviation=1.0), "max_speed_deviation"),
        (lambda: RandomSmoothTarget(rng=42), "rng"),
    ],
)
def test_bad_construction_raises(build, match):
    with pytest.raises(ValueError, match=match):
        build()


@pytest.mark.parametrize("name,model", MODELS[:3], ids=IDS[:3])
def test_bad_times_raise(name, model):
    with pytest.raises(ValueError, match=">= 0"):
        model.state(-0.1)
    with pytest.raises(ValueError, match="finite"):
        model.state(np.nan)
    with pytest.raises(ValueError, match="scalar"):
        model.state(np.array([1.0, 2.0]))
    with pytest.raises(ValueError, match="1-D"):
        model.states(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="NaN"):
        model.states([0.0, np.inf])
    with pytest.raises(ValueError, match=">= 0"):
        model.states([0.0, -1.0])
