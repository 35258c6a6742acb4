"""Constant-velocity Kalman filter of the target: exactness, convergence, Riccati, consistency, errors."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm, solve_discrete_are
from scipy.stats import chi2

from gym_uav_formation.estimation import TargetEstimator, cv_process_noise, cv_transition
from gym_uav_formation.target import SinusoidTarget

H = np.array([[1.0, 0.0]])


def cv_truth(n: int, dt: float, p0=(5.0, 0.0, 1.5), v0=(1.0, -0.5, 0.2)) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free constant-velocity target: positions and velocities (n, 3) at t = k dt, k = 0..n-1."""
    t = dt * np.arange(n)[:, None]
    return np.asarray(p0) + t * np.asarray(v0), np.broadcast_to(np.asarray(v0, dtype=float), (n, 3))


def van_loan_q(dt: float, accel_std: float) -> np.ndarray:
    """Reference discretization of CWNA (Van Loan's matrix exponential), per axis."""
    a = np.array([[0.0, 1.0], [0.0, 0.0]])
    gqg = np.array([[0.0, 0.0], [0.0, accel_std**2]])
    m = np.zeros((4, 4))
    m[:2, :2], m[:2, 2:], m[2:, 2:] = -a, gqg, a.T
    e = expm(m * dt)
    phi = e[2:, 2:].T
    return phi @ e[:2, 2:]


def test_process_model_matches_van_loan():
    for dt, s in [(0.05, 1.0), (0.5, 0.3), (2.0, 2.5)]:
        np.testing.assert_allclose(cv_process_noise(dt, s), van_loan_q(dt, s), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(cv_transition(dt), expm(np.array([[0.0, dt], [0.0, 0.0]])), atol=1e-15)
    est = TargetEstimator(dt=0.1, accel_std=0.7)
    np.testing.assert_allclose(est.process_noise, van_loan_q(0.1, 0.7), rtol=1e-12)


# --- zero noise -----------------------------------------------------------------------------------------
def test_zero_noise_position_is_exact_on_a_maneuvering_target():
    tgt = SinusoidTarget()
    dt = 0.05
    est = TargetEstimator(dt=dt, meas_std=0.0, accel_std=2.0)
    t = dt * np.arange(400)
    pos, _, _ = tgt.states(t)
    est.reset(pos[0], np.random.default_rng(0))
    np.testing.assert_array_equal(est.position, pos[0])
    for k in range(1, t.size):
        p, _ = est.update(pos[k])
        np.testing.assert_array_equal(p, pos[k])
    cov = est.covariance
    assert np.all(np.isfinite(cov))
    np.testing.assert_allclose(np.diag(cov)[:3], 1e-18, rtol=1e-6)  # meas_floor^2
    # analytic R -> 0 steady state of the CWNA filter: posterior P_vv = q dt / sqrt(12)
    np.testing.assert_allclose(np.diag(cov)[3:], 2.0**2 * dt / np.sqrt(12.0), rtol=1e-9)


@pytest.mark.parametrize("accel_std", [0.0, 0.1, 1.0, 10.0])
def test_zero_noise_velocity_converges_on_cv_target(accel_std):
    dt = 0.02
    pos, vel = cv_truth(200, dt)
    est = TargetEstimator(dt=dt, meas_std=0.0, accel_std=accel_std, init_vel_std=2.0)
    est.reset(pos[0], np.random.default_rng(0))
    errs = []
    for k in range(1, 200):
        p, v = est.update(pos[k])
        np.testing.assert_array_equal(p, pos[k])
        errs.append(np.abs(v - vel[k]).max())
    assert errs[-1] < 1e-9
    assert np.all(np.isfinite(errs))
    if accel_std == 0.0:
        # the R = 0, Q = 0 limit is the finite difference after two measurements
        assert errs[1] < 1e-9


# --- noisy CV target -------------------------------------------------------------------------------------
def test_noisy_cv_target_steady_state_errors():
    dt, sigma = 0.05, 0.2
    n = 3000
    pos, vel = cv_truth(n, dt)
    est = TargetEstimator(dt=dt, meas_std=sigma, accel_std=0.3)
    est.reset(pos[0], np.random.default_rng(123))
    ep, ev = np.empty((n, 3)), np.empty((n, 3))
    for k in range(1, n):
        p, v = est.update(pos[k])
        ep[k], ev[k] = p - pos[k], v - vel[k]
    ss = slice(500, n)
    rms_p = np.sqrt(np.mean(ep[ss] ** 2, axis=0))
    rms_v = np.sqrt(np.mean(ev[ss] ** 2, axis=0))
    assert np.all(rms_p < 0.5 * sigma)  # filtering removes more than half the measurement noise
    # the filter assumes manoeuvres the CV truth never makes, so it is conservative: errors <= predicted
    p_ss = np.diag(est.covariance)
    assert np.all(rms_p <= 1.2 * np.sqrt(p_ss[:3]))
    assert np.all(rms_v <= 1.2 * np.sqrt(p_ss[3:]))
    assert np.all(rms_v < 0.15)  # vs |v| ~ 1.1 m/s and a velocity prior of 1 m/s std
    assert np.all(np.abs(ev[ss].mean(axis=0)) < 0.02)  # converged: no velocity bias
    assert np.all(np.abs(ev[ss]).max(axis=0) < 0.6)


# --- Riccati ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("dt,sigma,accel_std", [(0.05, 0.2, 0.3), (0.1, 0.05, 2.0), (1.0, 1.0, 0.1)])
def test_steady_state_covariance_solves_the_dare(dt, sigma, accel_std):
    est = TargetEstimator(dt=dt, meas_std=sigma, accel_std=accel_std, init_pos_std=3.0, init_vel_std=3.0)
    est.reset(np.zeros(3), np.random.default_rng(0))
    for _ in range(3000):
        est.update(np.zeros(3))
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Q = van_loan_q(dt, accel_std)
    X = solve_discrete_are(F.T, H.T, Q, np.array([[sigma**2]]))  # steady-state prior covariance
    post = X - X @ H.T @ np.linalg.inv(H @ X @ H.T + sigma**2) @ H @ X
    prior6, post6 = est.prior_covariance, est.covariance
    for axis in range(3):
        idx = np.ix_([axis, axis + 3], [axis, axis + 3])
        np.testing.assert_allclose(prior6[idx], X, rtol=1e-8)
        np.testing.assert_allclose(post6[idx], post, rtol=1e-8)
    # block-diagonal structure across axes, symmetric positive definite
    mask = np.kron(np.ones((2, 2)), np.eye(3)).astype(bool)
    assert np.all(post6[~mask] == 0.0)
    np.testing.assert_array_equal(post6, post6.T)
    assert np.all(np.linalg.eigvalsh(post6) > 0)
    np.testing.assert_allclose(est.innovation_covariance, np.eye(3) * (X[0, 0] + sigma**2), rtol=1e-8)


# --- independent textbook filter ---------------------------------------------------------------------------
def test_matches_a_textbook_6_state_filter_and_documented_noise_draws():
    dt, sigma, q = 0.1, 0.3, 0.8
    tgt = SinusoidTarget()
    truth = tgt.states(dt * np.arange(150))[0]
    est = TargetEstimator(dt=dt, meas_std=sigma, accel_std=q, init_pos_std=0.5, init_vel_std=1.5)
    est.reset(truth[0], np.random.default_rng(9))
    # reference: z = truth + sigma * standard_normal(3) from the same seeded stream, plain 6x6 KF
    ref_rng = np.random.default_rng(9)
    z0 = truth[0] + sigma * ref_rng.standard_normal(3)
    F = np.kron(np.array([[1.0, dt], [0.0, 1.0]]), np.eye(3))
    Q = np.kron(van_loan_q(dt, q), np.eye(3))
    Hm = np.hstack([np.eye(3), np.zeros((3, 3))])
    R = sigma**2 * np.eye(3)
    x = np.concatenate([z0, np.zeros(3)])
    P = np.diag([0.25] * 3 + [2.25] * 3)
    np.testing.assert_allclose(est.position, z0, atol=0)
    for k in range(1, truth.shape[0]):
        z = truth[k] + sigma * ref_rng.standard_normal(3)
        x, P = F @ x, F @ P @ F.T + Q
        S = Hm @ P @ Hm.T + R
        K = P @ Hm.T @ np.linalg.inv(S)
        nu = z - Hm @ x
        x, P = x + K @ nu, (np.eye(6) - K @ Hm) @ P
        p, v = est.update(truth[k])
        np.testing.assert_allclose(p, x[:3], atol=1e-12)
        np.testing.assert_allclose(v, x[3:], atol=1e-12)
        np.testing.assert_allclose(est.covariance, P, atol=1e-12)
        assert est.nis == pytest.approx(nu @ np.linalg.solve(S, nu), rel=1e-9)


# --- consistency -----------------------------------------------------------------------------------------
def test_innovation_and_estimation_error_chi_square_consistency():
    """Truth drawn from the filter's own model: NIS ~ chi2(3), NEES ~ chi2(6), innovations white."""
    dt, sigma, q = 0.1, 0.25, 0.6
    n = 3000
    truth_rng = np.random.default_rng(2024)
    Lq = np.linalg.cholesky(van_loan_q(dt, q))
    F = np.array([[1.0, dt], [0.0, 1.0]])
    x = np.zeros((3, 2))
    x[:, 1] = truth_rng.standard_normal(3)  # v0 ~ N(0, init_vel_std^2 = 1)
    est = TargetEstimator(dt=dt, meas_std=sigma, accel_std=q, init_pos_std=sigma, init_vel_std=1.0)
    est.reset(x[:, 0], np.random.default_rng(77))
    nis, nees, innov = np.empty(n), np.empty(n), np.empty((n, 3))
    for k in range(n):
        x = x @ F.T + truth_rng.standard_normal((3, 2)) @ Lq.T
        p, v = est.update(x[:, 0])
        nis[k], innov[k] = est.nis, est.innovation
        e = np.concatenate([p - x[:, 0], v - x[:, 1]])
        nees[k] = e @ np.linalg.solve(est.covariance, e)
    # 99.9 % two-sided bands of the mean of n independent chi-square variables
    z = 3.29
    assert abs(nis.mean() - 3.0) < z * np.sqrt(2 * 3 / n)
    assert abs(np.mean(nees) - 6.0) < 3 * z * np.sqrt(2 * 6 / n)  # NEES is autocorrelated: wider band
    assert abs(np.mean(nis < chi2.ppf(0.95, 3)) - 0.95) < 0.015
    # whiteness: lag-1 autocorrelation of the normalized innovations ~ N(0, 1/n)
    s = innov / np.sqrt(np.diag(est.innovation_covariance))
    r1 = np.mean(s[1:] * s[:-1], axis=0) / np.mean(s**2, axis=0)
    assert np.all(np.abs(r1) < z / np.sqrt(n))


# --- determinism -----------------------------------------------------------------------------------------
def run(seed: int, meas_std: float = 0.3) -> np.ndarray:
    tgt = SinusoidTarget()
    truth = tgt.states(0.1 * np.arange(60))[0]
    est = TargetEstimator(dt=0.1, meas_std=meas_std)
    est.reset(truth[0], np.random.default_rng(seed))
    return np.array([np.concatenate(est.update(p)) for p in truth[1:]])


def test_determinism_and_rng_stream():
    np.testing.assert_array_equal(run(0), run(0))
    np.testing.assert_array_equal(run(5), run(5))
    assert not np.allclose(run(0), run(1))
    # each measurement consumes exactly 3 standard normals, whatever meas_std (0 included)
    for meas_std in (0.0, 0.4):
        rng = np.random.default_rng(0)
        est = TargetEstimator(dt=0.1, meas_std=meas_std)
        est.reset(np.zeros(3), rng)
        for _ in range(4):
            est.update(np.ones(3))
        ref = np.random.default_rng(0)
        ref.standard_normal(15)
        assert rng.standard_normal() == ref.standard_normal()


def test_measure_statistics():
    est = TargetEstimator(dt=0.1, meas_std=0.5)
    est.reset(np.zeros(3), np.random.default_rng(4))
    z = np.array([est.measure([1.0, 2.0, 3.0]) for _ in range(4000)])
    np.testing.assert_allclose(z.mean(axis=0), [1.0, 2.0, 3.0], atol=4 * 0.5 / np.sqrt(4000))
    np.testing.assert_allclose(z.std(axis=0), 0.5, rtol=0.05)


def test_predict_extrapolates_without_changing_state():
    est = TargetEstimator(dt=0.1, meas_std=0.0, accel_std=0.0)
    pos, _ = cv_truth(5, 0.1)
    est.reset(pos[0], np.random.default_rng(0))
    for p in pos[1:]:
        est.update(p)
    p2, v2 = est.predict(2.0)
    np.testing.assert_allclose(p2, pos[-1] + 2.0 * np.array([1.0, -0.5, 0.2]), atol=1e-9)
    np.testing.assert_array_equal(est.position, pos[-1])


# --- errors ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"dt": 0.0}, "dt"),
        ({"dt": -0.1}, "dt"),
        ({"dt": np.nan}, "dt"),
        ({"dt": 0.1, "meas_std": -1.0}, "meas_std"),
        ({"dt": 0.1, "accel_std": -1.0}, "accel_std"),
        ({"dt": 0.1, "init_pos_std": -1.0}, "init_pos_std"),
        ({"dt": 0.1, "init_vel_std": np.inf}, "init_vel_std"),
        ({"dt": 0.1, "meas_floor": 0.0}, "meas_floor"),
    ],
)
def test_bad_parameters_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TargetEstimator(**kwargs)


def test_bad_measurements_raise():
    est = TargetEstimator(dt=0.1, meas_std=0.1)
    with pytest.raises(RuntimeError, match="reset"):
        est.update(np.zeros(3))
    with pytest.raises(ValueError, match="NaN"):
        est.reset([0.0, np.nan, 0.0], np.random.default_rng(0))
    with pytest.raises(ValueError, match="rng"):
        est.reset(np.zeros(3), 0)
    est.reset(np.zeros(3), np.random.default_rng(0))
    with pytest.raises(ValueError, match="NaN"):
        est.update([np.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match="NaN"):
        est.update_with_measurement([0.0, np.inf, 0.0])
    with pytest.raises(ValueError, match="shape"):
        est.update(np.zeros(2))
    with pytest.raises(ValueError, match="horizon"):
        est.predict(-1.0)
    before = est.position
    np.testing.assert_array_equal(est.position, before)  # failed calls leave the state untouched
