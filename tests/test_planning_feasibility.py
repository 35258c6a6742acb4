"""Dynamic feasibility: limits from the Crazyflie parameters, time scaling, clipping."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gym_uav_formation.planning import (
    DynamicLimits,
    REST_ACCEL_PEAK,
    QuinticTrajectory,
    check_limits,
    make_feasible_trajectory,
    nominal_duration,
    plan_primitives,
)
from gym_uav_formation.sim.crazyflie import GRAVITY, load_crazyflie

PARAMS = load_crazyflie()
LIM = DynamicLimits.from_params(PARAMS)
N = 6


def dense_check(traj: QuinticTrajectory, limits: DynamicLimits = LIM) -> dict:
    """Check far denser than the planner samples, plus the hold phase past T."""
    out = check_limits(traj, limits, n_samples=1500)
    late = traj.evaluate(traj.end_time + 1.0, 1), traj.evaluate(traj.end_time + 1.0, 2)
    assert np.all(np.linalg.norm(late[0], axis=1) <= limits.max_speed * (1 + 1e-9))
    assert np.all(limits.accel_ok(late[1] / (1 + 1e-9)))
    return out


def assert_within(traj: QuinticTrajectory, limits: DynamicLimits = LIM) -> None:
    out = dense_check(traj, limits)
    assert out["feasible"].all(), {k: v for k, v in out.items() if k.startswith("max_")}
    # and the raw vehicle figures, with no margin at all
    assert np.all(out["max_speed"] <= PARAMS.max_speed)
    assert np.all(out["max_thrust"] <= PARAMS.max_thrust)


def test_limits_come_from_params():
    assert LIM.max_speed == pytest.approx(0.9 * PARAMS.max_speed)
    assert LIM.max_thrust == pytest.approx(0.8 * PARAMS.max_thrust)
    assert LIM.max_accel == pytest.approx(LIM.max_thrust / PARAMS.mass - GRAVITY)
    assert LIM.max_accel == pytest.approx((0.8 * PARAMS.thrust2weight - 1) * GRAVITY)
    strong = dataclasses.replace(PARAMS, thrust2weight=4.0)
    assert DynamicLimits.from_params(strong).max_accel > LIM.max_accel
    with pytest.raises(ValueError, match="weight"):
        DynamicLimits.from_params(PARAMS, thrust_margin=0.4)
    with pytest.raises(ValueError):
        DynamicLimits.from_params(PARAMS, speed_margin=1.5)
    assert DynamicLimits.from_params(PARAMS, max_tilt_deg=30).max_tilt == pytest.approx(np.deg2rad(30))


def test_accel_bound_implies_thrust_bound():
    rng = np.random.default_rng(0)
    d = rng.normal(size=(2000, 3))
    a = LIM.max_accel * d / np.linalg.norm(d, axis=1, keepdims=True)
    assert np.all(LIM.thrust_of(a) <= LIM.max_thrust * (1 + 1e-12))
    assert LIM.thrust_of(np.array([0, 0, LIM.max_accel])) == pytest.approx(LIM.max_thrust)


@settings(max_examples=60, deadline=None)
@given(a=arrays(np.float64, (8, 3), elements=st.floats(-60, 60)), tilt=st.sampled_from([None, 20.0, 60.0]))
def test_clip_acceleration_is_feasible_and_maximal(a, tilt):
    lim = DynamicLimits.from_params(PARAMS, max_accel=15.0, max_tilt_deg=tilt)  # thrust and tilt can bind
    c = lim.clip_acceleration(a)
    assert np.all(lim.accel_ok(c))
    np.testing.assert_allclose(np.cross(c, a), 0.0, atol=1e-9 * (1 + np.abs(a).max() ** 2))  # direction kept
    ok = lim.accel_ok(a)
    np.testing.assert_array_equal(c[ok], a[ok])
    grown = c[~ok] * (1 + 1e-6)
    assert not np.any(lim.accel_ok(grown) & (np.linalg.norm(c[~ok], axis=1) > 1e-9))


def test_rest_to_rest_is_feasible_at_nominal_duration():
    """The old "nominal" rule (still a choice): cruise at half the speed limit, floor by the rest-to-rest peaks."""
    rng = np.random.default_rng(5)
    n = 50
    p0 = rng.uniform(-5, 5, (n, 3))
    dp = rng.normal(size=(n, 3)) * rng.uniform(0.01, 12, (n, 1))
    z = np.zeros((n, 3))
    traj, info = make_feasible_trajectory(p0, z, z, p0 + dp, z, z, PARAMS, timing="nominal", return_info=True)
    D = np.linalg.norm(dp, axis=1)
    inner = LIM.shrunk(0.99)  # the planner works 1 % inside the limits
    T0 = np.maximum.reduce(
        [np.full(n, 0.5), D / (0.5 * inner.max_speed), np.sqrt(REST_ACCEL_PEAK * D / inner.max_accel)]
    )
    np.testing.assert_allclose(info["duration_nominal"], T0)
    np.testing.assert_allclose(nominal_duration(dp, inner, timing="nominal"), T0)
    np.testing.assert_allclose(traj.durations, T0)  # no time scaling needed
    assert np.all(info["level"] == 0) and info["feasible"].all()
    assert not info["initial_clipped"].any() and not info["terminal_clipped"].any()
    assert_within(traj)
    # the acceleration term is tight: at T0 the peak acceleration reaches the limit for long hops
    long = D > 5
    assert np.any(long)
    peaks = check_limits(traj, LIM, n_samples=4001)["max_accel"][long]
    np.testing.assert_allclose(peaks[T0[long] > D[long] / (0.5 * inner.max_speed)], inner.max_accel, rtol=1e-6)


def _path_length(traj: QuinticTrajectory, i: int) -> float:
    from scipy.integrate import quad

    speed = lambda t: float(np.linalg.norm(traj.evaluate(np.array([t]), 1)[0, i]))  # noqa: E731
    return quad(speed, 0.0, float(traj.durations[i]), limit=200, epsabs=1e-10, epsrel=1e-10)[0]


def test_mean_speed_rule_flies_the_mean_of_its_boundary_speeds():
    """By quadrature, not by the formula: path length / duration = (|v0| + |vT|) / 2 for collinear boundaries."""
    rng = np.random.default_rng(11)
    n = 40
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    s0, sT = rng.uniform(0.2, 4.0, n), rng.uniform(0.2, 4.0, n)
    D = rng.uniform(0.5, 9.5, n)
    z = np.zeros((n, 3))
    traj, info = make_feasible_trajectory(z, s0[:, None] * u, z, D[:, None] * u, sT[:, None] * u, z, PARAMS,
                                          return_info=True)
    # where neither the feasibility floor nor time scaling changed the rule's duration
    free = (info["level"] == 0) & np.isclose(traj.durations, 2 * D / (s0 + sT), rtol=1e-12)
    assert free.sum() >= 25
    for i in np.flatnonzero(free):
        assert _path_length(traj, i) / traj.durations[i] == pytest.approx(0.5 * (s0[i] + sT[i]), rel=1e-6)
    assert_within(traj)
    # a UAV that keeps pace with a 1 m/s target moves about 0.5 m in one 0.5 s decision, whatever the segment length
    for length in (0.5, 5.0, 9.5):
        one = make_feasible_trajectory(z[:1], np.array([[1.0, 0, 0]]), z[:1], np.array([[length, 0, 0]]),
                                       np.array([[1.0, 0, 0]]), z[:1], PARAMS)
        assert one.evaluate(0.5)[0, 0] == pytest.approx(0.5, abs=1e-9)


def test_mean_speed_rule_floor_and_cap():
    z = np.zeros((3, 3))
    dp = np.array([[2.0, 0, 0], [9.0, 0, 0], [0.3, 0, 0]])
    v = np.array([[0.0, 0, 0], [7.4, 0, 0], [0.0, 0, 0]])
    assert nominal_duration(dp[1:2] * 0.01, LIM, v0=v[1:2], vT=v[1:2])[0] == 0.5  # t_min
    inner = LIM.shrunk(0.99)
    T0 = nominal_duration(dp, inner, v0=v, vT=v)
    assert T0[0] == 30.0  # hover to hover: no speed asked for, t_max
    assert T0[1] == pytest.approx(2 * 9.0 / 14.8)  # a straight line at 7.4 m/s: no rest-to-rest floor
    assert T0[2] == 30.0
    traj, info = make_feasible_trajectory(z, v, z, dp, v, z, PARAMS, return_info=True)
    np.testing.assert_allclose(info["duration_nominal"], T0)
    assert_within(traj)
    with pytest.raises(ValueError, match="timing"):
        nominal_duration(dp, inner, timing="fast")
    with pytest.raises(ValueError, match="timing"):
        make_feasible_trajectory(z, v, z, dp, v, z, PARAMS, timing="fast")


def test_requested_terminal_state_is_kept_when_feasible():
    p0 = np.zeros((2, 3))
    pT = np.array([[5.0, 0, 0], [0.0, 2.0, 1.0]])
    vT = np.array([[2.0, 0, 0], [0, 1.0, 0]])
    aT = np.array([[1.0, 0, 0], [0, 0, -1.0]])
    traj, info = make_feasible_trajectory(p0, p0, p0, pT, vT, aT, PARAMS, return_info=True)
    assert np.all(info["level"] == 0) and info["feasible"].all()
    for got, want in zip(traj.terminal_state(), (pT, vT, aT)):
        np.testing.assert_allclose(got, want, atol=1e-9)
    assert np.all(traj.durations >= info["duration_nominal"])
    traj2 = make_feasible_trajectory(p0, p0, p0, pT, vT, aT, PARAMS, duration=[4.0, 0.1])
    assert traj2.durations[0] == pytest.approx(4.0)  # explicit T0 ...
    assert traj2.durations[1] >= 0.5  # ... still at least t_min


def test_time_scaling_stretches_aggressive_segments():
    p0 = np.zeros((1, 3))
    pT = np.array([[7.5, 0.0, 0.0]])
    traj, info = make_feasible_trajectory(p0, p0, p0, pT, p0, p0, PARAMS, duration=0.6, return_info=True)
    naive = QuinticTrajectory.from_boundary(p0, p0, p0, pT, p0, p0, 0.6)
    assert not check_limits(naive, LIM)["feasible"][0]  # the 0.6 s segment violates the limits
    assert traj.durations[0] > 0.6 and info["level"][0] == 0
    assert_within(traj)
    # the shortest feasible candidate is kept: the previous candidate must be infeasible
    ratio = (30.0 / 0.6) ** (1 / 32)
    shorter = QuinticTrajectory.from_boundary(p0, p0, p0, pT, p0, p0, traj.durations / ratio)
    assert not check_limits(shorter, LIM.shrunk(0.99), n_samples=64)["feasible"][0]


def test_over_limit_boundary_states_are_clipped():
    n = 4
    p0 = np.zeros((n, 3))
    v0 = np.array([[20.0, 0, 0], [0, 0, 0], [0, 0, 0], [5, 0, 0]])
    a0 = np.array([[0, 0, 0], [0, 0, -30.0], [0, 0, 0], [8.0, 0, 0]])
    vT = np.array([[0, 0, 0], [0, 0, 0], [0, 50.0, 0], [0, 0, 0]])
    aT = np.array([[0, 0, 0], [0, 0, 0], [40.0, 0, 40.0], [0, 0, 0]])
    pT = np.tile([5.0, 0, 0], (n, 1))
    traj, info = make_feasible_trajectory(p0, v0, a0, pT, vT, aT, PARAMS, return_info=True)
    np.testing.assert_array_equal(info["initial_clipped"], [True, True, False, True])
    np.testing.assert_array_equal(info["terminal_clipped"], [False, False, True, False])
    assert info["feasible"].all()
    assert_within(traj)
    np.testing.assert_allclose(traj.evaluate(0.0), p0, atol=1e-12)  # position stays continuous
    np.testing.assert_allclose(traj.terminal_state()[0], pT, atol=1e-9)
    v_start = traj.evaluate(0.0, 1)
    assert np.linalg.norm(v_start[0]) == pytest.approx(0.99 * LIM.max_speed)
    np.testing.assert_allclose(v_start[0] / np.linalg.norm(v_start[0]), [1, 0, 0])


def test_check_limits_flags_violations():
    p0 = np.zeros((2, 3))
    pT = np.array([[10.0, 0, 0], [1.0, 0, 0]])
    traj = QuinticTrajectory.from_boundary(p0, p0, p0, pT, p0, p0, [0.5, 5.0])
    out = check_limits(traj, PARAMS)
    np.testing.assert_array_equal(out["feasible"], [False, True])
    assert not out["speed_ok"][0] and not out["accel_ok"][0] and not out["thrust_ok"][0]
    assert out["max_speed"][1] == pytest.approx(1.875 * 1.0 / 5.0, rel=1e-4)  # rest-to-rest peak 15 D / (8 T)
    assert out["tilt_ok"].all()  # tilt check off by default
    tilted = check_limits(traj, DynamicLimits.from_params(PARAMS, max_tilt_deg=5.0))
    assert not tilted["tilt_ok"][0]


def _uav_states(draw_v, draw_a, scale):
    v0 = LIM.clip_velocity(draw_v * LIM.max_speed) * scale
    a0 = LIM.clip_acceleration(draw_a * LIM.max_accel) * scale
    return v0, a0


extreme = st.sampled_from([-1.0, 1.0]) | st.floats(-1, 1)


@settings(max_examples=150, deadline=None)
@given(
    p0=arrays(np.float64, (N, 3), elements=st.floats(-100, 100)),
    dv=arrays(np.float64, (N, 3), elements=st.floats(-1.2, 1.2)),
    da=arrays(np.float64, (N, 3), elements=st.floats(-1.2, 1.2)),
    scale=st.sampled_from([0.0, 0.5, 1.0, 1.5]),
    idx=arrays(np.int64, N, elements=st.integers(0, 14)),
    u=arrays(np.float64, (N, 9), elements=extreme),
    psi=arrays(np.float64, N, elements=st.floats(-4, 4)),
)
def test_planned_references_never_exceed_limits(p0, dv, da, scale, idx, u, psi):
    v0, a0 = _uav_states(dv, da, scale)
    traj, info = plan_primitives(p0, v0, a0, idx, u, psi, PARAMS, return_info=True)
    assert info["feasible"].all()
    assert_within(traj)
    np.testing.assert_allclose(traj.evaluate(0.0), p0, atol=1e-9)
    np.testing.assert_allclose(traj.terminal_state()[0], p0 + info["terminal"].offset, atol=1e-8)
    keep = ~info["initial_clipped"] & (info["level"] < 3)
    np.testing.assert_allclose(traj.evaluate(0.0, 1)[keep], v0[keep], atol=1e-9)
    np.testing.assert_allclose(traj.evaluate(0.0, 2)[keep], a0[keep], atol=1e-9)


@settings(max_examples=100, deadline=None)
@given(
    bc=arrays(np.float64, (5, N, 3), elements=st.floats(-40, 40)),
    tilt=st.sampled_from([None, 25.0]),
    T=st.none() | st.floats(0.01, 10),
)
def test_raw_boundary_states_never_exceed_limits(bc, tilt, T):
    """Arbitrary (also wildly infeasible) boundary states: the reference is still within the limits."""
    lim = DynamicLimits.from_params(PARAMS, max_tilt_deg=tilt)
    v0, a0, dp, vT, aT = bc
    p0 = np.zeros((N, 3))
    traj, info = make_feasible_trajectory(p0, v0, a0, dp / 4, vT, aT, lim, duration=T, return_info=True)
    assert info["feasible"].all()
    out = dense_check(traj, lim)
    assert out["feasible"].all()
    np.testing.assert_allclose(traj.terminal_state()[0], dp / 4, atol=1e-8)


def test_batch_equals_one_uav_at_a_time():
    """Vectorized planning of 16 UAVs gives what planning each alone gives (no cross-talk)."""
    rng = np.random.default_rng(3)
    n = 16
    p0 = rng.uniform(-10, 10, (n, 3))
    v0, a0 = _uav_states(rng.uniform(-1, 1, (n, 3)), rng.uniform(-1, 1, (n, 3)), 0.5)
    u = rng.choice([-1.0, 1.0], (n, 9))
    idx, yaw = rng.integers(0, 15, n), rng.uniform(-3, 3, n)
    batch = plan_primitives(p0, v0, a0, idx, u, yaw, PARAMS)
    for i in range(n):
        one = plan_primitives(p0[i:i + 1], v0[i:i + 1], a0[i:i + 1], idx[i:i + 1], u[i:i + 1], yaw[i:i + 1], PARAMS)
        np.testing.assert_allclose(one.coeffs[0], batch.coeffs[i], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(one.durations[0], batch.durations[i], rtol=1e-12)
