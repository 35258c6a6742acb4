"""Quintic boundary-value trajectories."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.integrate import quad

from gym_uav_formation.planning import QuinticTrajectory, quintic_coefficients


def random_boundary(rng: np.random.Generator, n: int):
    p0 = rng.uniform(-50, 50, (n, 3))
    pT = p0 + rng.uniform(-8, 8, (n, 3))
    v0, vT = rng.uniform(-8, 8, (2, n, 3))
    a0, aT = rng.uniform(-10, 10, (2, n, 3))
    T = rng.uniform(0.2, 6.0, n)
    return p0, v0, a0, pT, vT, aT, T


def solve_linear(p0, v0, a0, pT, vT, aT, T):
    """Reference: the 6x6 boundary system solved per UAV with numpy.linalg.solve."""
    n = p0.shape[0]
    out = np.empty((n, 3, 6))
    for i in range(n):
        t = T[i]
        A = np.array([
            [1, 0, 0, 0, 0, 0],
            [0, 1, 0, 0, 0, 0],
            [0, 0, 2, 0, 0, 0],
            [1, t, t**2, t**3, t**4, t**5],
            [0, 1, 2 * t, 3 * t**2, 4 * t**3, 5 * t**4],
            [0, 0, 2, 6 * t, 12 * t**2, 20 * t**3],
        ])
        rhs = np.stack([p0[i], v0[i], a0[i], pT[i], vT[i], aT[i]])  # (6, 3)
        out[i] = np.linalg.solve(A, rhs).T
    return out


@pytest.fixture(scope="module")
def case():
    rng = np.random.default_rng(1)
    bc = random_boundary(rng, 40)
    return bc, QuinticTrajectory.from_boundary(*bc)


def test_boundary_conditions(case):
    (p0, v0, a0, pT, vT, aT, T), traj = case
    assert traj.coeffs.shape == (40, 3, 6) and traj.durations.shape == (40,)
    for got, want in zip(traj.initial_state(), (p0, v0, a0)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    for got, want in zip(traj.terminal_state(), (pT, vT, aT)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    # per-UAV times (M, N): column i evaluated at its own T_i
    for k, want in enumerate((pT, vT, aT)):
        np.testing.assert_allclose(traj.evaluate(T[None], k)[0], want, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(
    bc=arrays(np.float64, (6, 4, 3), elements=st.floats(-20, 20)),
    T=arrays(np.float64, 4, elements=st.floats(0.05, 20)),
)
def test_boundary_conditions_property(bc, T):
    traj = QuinticTrajectory.from_boundary(*bc, T)
    p0, v0, a0, pT, vT, aT = bc
    scale = 1.0 + np.abs(bc).max()
    for got, want in zip(traj.initial_state(), (p0, v0, a0)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * scale)
    pe, ve, ae = (traj.evaluate(T[None], k)[0] for k in range(3))
    np.testing.assert_allclose(pe, pT, rtol=0, atol=1e-9 * scale * 10)
    np.testing.assert_allclose(ve, vT, rtol=0, atol=1e-9 * scale * 10)
    np.testing.assert_allclose(ae, aT, rtol=0, atol=1e-9 * scale * 10)


def test_matches_linear_solve(case):
    bc, traj = case
    ref = solve_linear(*bc)
    np.testing.assert_allclose(traj.coeffs, ref, rtol=1e-9, atol=1e-9)


def test_broadcasts_over_leading_dims(case):
    (p0, v0, a0, pT, vT, aT, T), traj = case
    Ts = np.stack([T, 2 * T], axis=1)  # (N, 2) candidate durations
    c = quintic_coefficients(p0[:, None], v0[:, None], a0[:, None], pT[:, None], vT[:, None], aT[:, None], Ts)
    assert c.shape == (40, 2, 3, 6)
    np.testing.assert_allclose(c[:, 0], traj.coeffs)
    np.testing.assert_allclose(c[:, 1], QuinticTrajectory.from_boundary(p0, v0, a0, pT, vT, aT, 2 * T).coeffs)


@pytest.mark.parametrize("order", [1, 2, 3, 4])
def test_derivatives_match_finite_differences(case, order):
    _, traj = case
    h = 1e-4
    t = np.linspace(0.05, 0.15, 7)  # inside every segment (T >= 0.2)
    num = (traj.evaluate(t + h, order - 1) - traj.evaluate(t - h, order - 1)) / (2 * h)
    ana = traj.evaluate(t, order)
    scale = 1.0 + np.abs(ana).max()
    np.testing.assert_allclose(num, ana, rtol=0, atol=1e-5 * scale)


def test_evaluate_shapes_and_per_uav_times(case):
    _, traj = case
    assert traj.evaluate(0.1).shape == (40, 3)
    assert traj.evaluate(np.array([0.0, 0.1, 0.2])).shape == (3, 40, 3)
    t = np.random.default_rng(0).uniform(0, 0.2, (5, 40))
    per = traj.evaluate(t, 1)
    assert per.shape == (5, 40, 3)
    for m in range(5):
        for i in (0, 17, 39):
            np.testing.assert_allclose(per[m, i], traj.evaluate(t[m, i], 1)[i])


def test_past_end_hold_and_extrapolate(case):
    (p0, v0, a0, pT, vT, aT, T), traj = case
    late = T.max() + 1.0
    np.testing.assert_allclose(traj.evaluate(late, 0), pT, atol=1e-9)
    np.testing.assert_allclose(traj.evaluate(late, 1), vT, atol=1e-9)
    np.testing.assert_allclose(traj.evaluate(late, 2), aT, atol=1e-9)
    assert np.all(traj.evaluate(late, 3) == 0) and np.all(traj.evaluate(late, 4) == 0)
    ext = traj.evaluate(late, 0, past_end="extrapolate")
    c = traj.coeffs
    np.testing.assert_allclose(ext, np.polynomial.polynomial.polyval(late, c.transpose(2, 0, 1)), rtol=1e-12)
    # exactly at T the snap is the polynomial's, not zero
    j = traj.evaluate(T[None], 4)[0]
    np.testing.assert_allclose(j, 24 * c[..., 4] + 120 * c[..., 5] * T[:, None])


def test_sample(case):
    _, traj = case
    times, pos = traj.sample(0.1)
    assert times[0] == 0.0 and times[-1] <= traj.end_time + 1e-12 and traj.end_time - times[-1] < 0.1
    assert pos.shape == (times.size, 40, 3)
    times, vel = traj.sample(0.5, order=1, t_end=2.0)
    np.testing.assert_allclose(times, [0, 0.5, 1.0, 1.5, 2.0])
    assert vel.shape == (5, 40, 3)


def test_straight_line_is_exact():
    p0 = np.array([[1.0, 2.0, 3.0]])
    v = np.array([[2.0, -1.0, 0.5]])
    traj = QuinticTrajectory.from_boundary(p0, v, np.zeros((1, 3)), p0 + 3 * v, v, np.zeros((1, 3)), 3.0)
    np.testing.assert_allclose(traj.coeffs[..., 2:], 0.0, atol=1e-12)
    assert traj.snap_integral()[0] == pytest.approx(0.0, abs=1e-20)


def test_snap_and_jerk_integrals_match_quadrature(case):
    _, traj = case
    snap = traj.snap_integral()
    jerk = traj.jerk_integral()
    for i in range(0, 40, 7):
        T = traj.durations[i]
        f = lambda t, k: float(np.sum(traj.evaluate(t, k)[i] ** 2))  # noqa: E731
        assert snap[i] == pytest.approx(quad(f, 0, T, args=(4,), epsabs=0, epsrel=1e-12)[0], rel=1e-9)
        assert jerk[i] == pytest.approx(quad(f, 0, T, args=(3,), epsabs=0, epsrel=1e-12)[0], rel=1e-9)
    # composite Simpson on a fine grid, all UAVs at once (per-UAV times)
    m = 2001
    t = traj.durations[None, :] * np.linspace(0, 1, m)[:, None]
    s2 = np.sum(traj.evaluate(t, 4) ** 2, axis=-1)  # (m, N)
    h = traj.durations / (m - 1)
    simpson = h / 3 * (s2[0] + s2[-1] + 4 * s2[1:-1:2].sum(0) + 2 * s2[2:-1:2].sum(0))
    np.testing.assert_allclose(snap, simpson, rtol=1e-9)


def test_rest_to_rest_snap_integral_closed_form():
    # rest to rest over D in T: p = D (10 s^3 - 15 s^4 + 6 s^5), snap = 360 D (2 s - 1) / T^4,
    # so int_0^T snap^2 dt = 360^2 D^2 / T^7 * int_0^1 (2 s - 1)^2 ds = 43200 D^2 / T^7
    D, T = 2.0, 1.5
    traj = QuinticTrajectory.from_boundary(np.zeros(3), np.zeros(3), np.zeros(3), [D, 0, 0], np.zeros(3),
                                           np.zeros(3), T)
    np.testing.assert_allclose(traj.coeffs[0, 0, 3:], [10 * D / T**3, -15 * D / T**4, 6 * D / T**5])
    assert traj.snap_integral()[0] == pytest.approx(43200 * D**2 / T**7, rel=1e-12)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(T=0.0), "duration"),
        (dict(T=np.array([1.0, -1.0])), "duration"),
        (dict(T=np.array([1.0, 2.0, 3.0])), "duration"),
        (dict(p0=np.full((2, 3), np.nan)), "NaN"),
        (dict(v0=np.zeros((2, 2))), r"\(N, 3\)"),
        (dict(a0=np.zeros((3, 3))), "disagree"),
    ],
)
def test_from_boundary_validation(kwargs, match):
    args = dict(p0=np.zeros((2, 3)), v0=np.zeros((2, 3)), a0=np.zeros((2, 3)), pT=np.ones((2, 3)),
                vT=np.zeros((2, 3)), aT=np.zeros((2, 3)), T=1.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        QuinticTrajectory.from_boundary(**args)


def test_evaluate_validation(case):
    _, traj = case
    with pytest.raises(ValueError, match=">= 0"):
        traj.evaluate(-0.1)
    with pytest.raises(ValueError, match="NaN"):
        traj.evaluate(np.array([0.0, np.nan]))
    with pytest.raises(ValueError, match="order"):
        traj.evaluate(0.1, order=5)
    with pytest.raises(ValueError, match="past_end"):
        traj.evaluate(0.1, past_end="wrap")
    with pytest.raises(ValueError):
        traj.evaluate(np.zeros((2, 3)))
    with pytest.raises(ValueError):
        traj.sample(0.0)
    with pytest.raises(ValueError):
        QuinticTrajectory(np.zeros((2, 3, 5)), np.ones(2))
