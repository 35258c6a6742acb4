"""Tests of the eq. 8 composite reward against independent loop computations."""

import importlib
import math

import numpy as np
import pytest

from gym_uav_formation.rewards import (
    TERMS,
    RewardConfig,
    compute_reward,
    formation_errors_along,
    sample_times,
    sample_trajectory,
    snap_from_positions,
)
from gym_uav_formation.sim.obstacles import CylinderField


# ----------------------------------------------------------------------------- references
def _ref_laplacian(p):
    n = len(p)
    a = [[sum((p[i][k] - p[j][k]) ** 2 for k in range(3)) for j in range(n)] for i in range(n)]
    d = [sum(row) for row in a]
    return [[(1.0 if i == j else 0.0) - a[i][j] / math.sqrt(d[i] * d[j]) for j in range(n)] for i in range(n)]


def ref_formation_error(positions, desired):
    """Loop reference of ||L - L_des||_F^2 (FACTS.md), vectorized only over leading dims."""
    pos = np.asarray(positions, float)
    ld = _ref_laplacian(np.asarray(desired, float).tolist())
    flat = pos.reshape(-1, *pos.shape[-2:])
    out = []
    for p in flat:
        lp = _ref_laplacian(p.tolist())
        out.append(sum((lp[i][j] - ld[i][j]) ** 2 for i in range(len(lp)) for j in range(len(lp))))
    return np.array(out).reshape(pos.shape[:-2])


def _import_first(*names):
    for mod, attr in names:
        try:
            return getattr(importlib.import_module(mod), attr)
        except (ImportError, AttributeError):
            continue
    return None


REAL_FE = _import_first(("gym_uav_formation.formation", "formation_error"), ("gym_uav_formation.formation.laplacian", "formation_error"))
QUINTIC = _import_first(("gym_uav_formation.planning", "QuinticTrajectory"), ("gym_uav_formation.planning.quintic", "QuinticTrajectory"))
FE = REAL_FE or ref_formation_error

TEMPLATE = np.array([[np.cos(a), np.sin(a), 0.0] for a in np.linspace(0, 2 * np.pi, 5, endpoint=False)])  # circle, N = 5
FIELD = CylinderField.from_rows([(3.0, 0.0, 0.5, 5.0), (-2.0, 2.0, 0.4, 4.0)])


def _episode(seed=0, m=12, n=5):
    rng = np.random.default_rng(seed)
    pos = TEMPLATE[None] * 1.3 + rng.normal(0, 0.2, (m, n, 3)) + [0, 0, 1.5]
    tgt = rng.normal(0, 0.3, (m, 3)) + [0, 0, 1.5]
    snap = rng.normal(0, 2.0, (m, n, 3))
    return pos, tgt, snap


# ----------------------------------------------------------------------------- tests
def test_weighted_terms_sum_to_total():
    pos, tgt, snap = _episode()
    cfg = RewardConfig(dt=0.05)
    out = compute_reward(pos, tgt, snap, TEMPLATE, FIELD, cfg, formation_error_fn=FE)
    w = {"r_f": 1.0, "r_t": 1.5, "r_o": 2.0, "r_s": 0.1, "r_z": 0.0}
    assert cfg.weights == w
    total = np.zeros(5)
    for k in TERMS:
        assert out[k].shape == (5,)
        np.testing.assert_allclose(out["weighted_" + k], w[k] * out[k], rtol=1e-15)
        total += out["weighted_" + k]
        assert out["team_" + k] == pytest.approx(out[k].mean())
        assert np.all(out[k] <= 0)
    np.testing.assert_allclose(out["total"], total, rtol=1e-14)
    assert out["team_total"] == pytest.approx(out["total"].mean())
    assert out["team_total"] == pytest.approx(sum(out["team_weighted_" + k] for k in TERMS))
    assert out["num_samples"] == 12 and out["dt"] == 0.05 and out["sample"] == "planned"
    # team-level terms are shared by all agents
    assert np.all(out["r_f"] == out["r_f"][0]) and np.all(out["r_t"] == out["r_t"][0])
    assert np.all(out["r_z"] == out["r_z"][0]) and out["r_z"][0] < 0  # the swarm is 1.3x the template


def test_terms_against_independent_loops():
    pos, tgt, snap = _episode(1)
    dt, d0 = 0.1, 0.7
    scale = 3.0
    cfg = RewardConfig(dt=dt, d0=d0, snap_scale=scale)
    out = compute_reward(pos, tgt, snap, TEMPLATE, FIELD, cfg, formation_error_fn=ref_formation_error)
    m, n, _ = pos.shape
    rf = -sum(ref_formation_error(pos[k], TEMPLATE) for k in range(m)) * dt
    rt = -sum(sum((pos[k, :, a].mean() - tgt[k, a]) ** 2 for a in range(3)) for k in range(m)) * dt
    ro = np.zeros(n)
    rs = np.zeros(n)
    for i in range(n):
        for k in range(m):
            x, y, z = pos[k, i]
            d = math.inf
            for cx, cy, r, h in FIELD.data:  # all points are below the tops: horizontal distance
                assert z < h
                d = min(d, math.hypot(x - cx, y - cy) - r)
            ro[i] -= math.exp(-d + d0) * dt
            rs[i] -= sum((snap[k, i, a] / scale) ** 2 for a in range(3)) * dt

    def radius(points):
        c = [sum(p[a] for p in points) / len(points) for a in range(3)]
        return math.sqrt(sum(sum((p[a] - c[a]) ** 2 for a in range(3)) for p in points) / len(points))

    rz = -sum(math.log(radius(pos[k]) / radius(TEMPLATE)) ** 2 for k in range(m)) * dt
    np.testing.assert_allclose(out["r_z"], rz, rtol=1e-12)
    np.testing.assert_allclose(out["r_f"], rf, rtol=1e-12)
    np.testing.assert_allclose(out["r_t"], rt, rtol=1e-12)
    np.testing.assert_allclose(out["r_o"], ro, rtol=1e-12)
    np.testing.assert_allclose(out["r_s"], rs, rtol=1e-12)
    # precomputed arrays give the same answer without the formation module or the field
    f = formation_errors_along(pos, TEMPLATE, ref_formation_error)
    from gym_uav_formation.distance import signed_distance

    d = signed_distance(pos, FIELD, ground=False)
    out2 = compute_reward(pos, tgt, snap, None, None, cfg, formation_errors=f, distances=d)
    for k in ("r_f", "r_t", "r_o", "r_s", "total"):  # r_z needs the template: 0 here, and lambda_z is 0
        np.testing.assert_allclose(out2[k], out[k], rtol=1e-12)
    assert np.all(out2["r_z"] == 0.0)
    with pytest.raises(ValueError, match="template"):
        compute_reward(pos, tgt, snap, None, None, RewardConfig(lambda_z=1.0), formation_errors=f, distances=d)


def test_perfect_swarm_scores_zero_and_ground_option():
    m = 6
    pos = np.broadcast_to(TEMPLATE + [0, 0, 1.5], (m, 5, 3)).copy()
    tgt = np.array([0.0, 0.0, 1.5])
    out = compute_reward(pos, tgt, np.zeros((m, 5, 3)), TEMPLATE, CylinderField(), RewardConfig(), formation_error_fn=FE)
    for k in TERMS + ("total",):
        np.testing.assert_allclose(out[k], 0.0, atol=1e-12)
    # the ground counts only when asked: penalty exp(d0 - z) per second at altitude z
    out_g = compute_reward(pos, tgt, np.zeros((m, 5, 3)), TEMPLATE, None, RewardConfig(ground=True), formation_error_fn=FE)
    np.testing.assert_allclose(out_g["r_o"], -m * math.exp(0.5 - 1.5) * 0.1, rtol=1e-12)


def test_monotonicity():
    m = 5
    base = np.broadcast_to(TEMPLATE * 1.5 + [0, 0, 1.5], (m, 5, 3)).copy()
    tgt = np.zeros((m, 3)) + [0, 0, 1.5]
    field = CylinderField.from_rows([(4.0, 0.0, 0.5, 5.0)])
    cfg = RewardConfig()

    def r(pos, snap=None, target=tgt):
        s = np.zeros((m, 5, 3)) if snap is None else snap
        return compute_reward(pos, target, s, TEMPLATE, field, cfg, formation_error_fn=FE)

    ref = r(base)
    # UAV 0 sits at x = 1.5 on the way to the cylinder at x = 4: moving it closer lowers its r_o only
    prev = ref["r_o"][0]
    for shift in (0.5, 1.0, 1.5, 1.9):
        pos = base.copy()
        pos[:, 0, 0] += shift
        out = r(pos)
        assert out["r_o"][0] < prev
        np.testing.assert_array_equal(out["r_o"][1:], ref["r_o"][1:])
        prev = out["r_o"][0]
    # target farther from the centroid -> lower r_t
    vals = [r(base, target=tgt + [off, 0, 0])["r_t"][0] for off in (0.0, 0.2, 0.5, 1.0)]
    assert vals[0] == pytest.approx(0.0, abs=1e-12) and np.all(np.diff(vals) < 0)
    # growing distortion of the formation -> lower r_f (scaling alone changes nothing)
    assert r(base * 2.0)["r_f"][0] == pytest.approx(0.0, abs=1e-12)
    vals = []
    for amount in (0.0, 0.1, 0.3, 0.6):
        pos = base.copy()
        pos[:, 0, :2] *= 1 + amount
        vals.append(r(pos)["r_f"][0])
    assert vals[0] == pytest.approx(0.0, abs=1e-12) and np.all(np.diff(vals) < 0)
    # larger snap -> lower r_s
    snap = np.random.default_rng(0).normal(size=(m, 5, 3))
    vals = [r(base, snap * s)["r_s"] for s in (0.0, 0.5, 1.0, 2.0)]
    assert np.all(np.diff(np.array(vals), axis=0) < 0)
    # r_o at the safety margin is exp(0) = 1 per second per sample
    pos = base.copy()
    pos[:, 0] = [4.0 - 0.5 - cfg.d0, 0.0, 1.5]
    assert r(pos)["r_o"][0] == pytest.approx(-m * cfg.dt)


def _quintic_coeffs():
    rng = np.random.default_rng(7)
    return rng.normal(0, 1.0, (2, 3, 6))


def _poly(c, t, order):
    """Independent polynomial evaluation, (M, N, 3)."""
    out = np.zeros((len(t),) + c.shape[:2])
    for j in range(order, 6):
        fac = math.factorial(j) / math.factorial(j - order)
        out += fac * c[None, :, :, j] * t[:, None, None] ** (j - order)
    return out


def _snap_integral(c, T):
    """Closed form of int_0^T ||24 c4 + 120 c5 t||^2 dt per UAV."""
    a, b = 24 * c[..., 4], 120 * c[..., 5]
    return np.sum(a * a * T + a * b * T**2 + b * b * T**3 / 3, axis=-1)


def test_snap_riemann_sum_converges_to_closed_form():
    c = _quintic_coeffs()
    T = 2.0
    exact = _snap_integral(c, T)
    errs = []
    for dt in (0.1, 0.01, 0.001):
        t = sample_times(T, dt)
        assert t[-1] == pytest.approx(T) and len(t) == round(T / dt) + 1
        pos = _poly(c, t, 0)
        out = compute_reward(pos, pos.mean(1), _poly(c, t, 4), None, None, RewardConfig(dt=dt, snap_scale=1.0), formation_errors=np.zeros(len(t)))
        errs.append(np.max(np.abs(-out["r_s"] - exact) / exact))
    assert errs[-1] < 5e-3
    assert errs[0] / errs[1] > 5 and errs[1] / errs[2] > 5  # first order in dt


@pytest.mark.skipif(QUINTIC is None, reason="planning.QuinticTrajectory not available yet")
def test_snap_term_with_quintic_trajectory():
    rng = np.random.default_rng(3)
    n = 3
    durs = np.array([2.0, 1.5, 1.0])
    traj = QUINTIC.from_boundary(rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), rng.normal(size=(n, 3)) + 4, rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), durs)
    # closed form from two evaluations: snap is linear in t on [0, T_i]
    s0 = traj.evaluate(np.array([0.0]), 4)[0]
    sT = traj.evaluate(durs[None, :] * np.ones((1, n)), 4, past_end="extrapolate")[0]
    a, b = s0, (sT - s0) / durs[:, None]
    exact = np.sum(a * a, 1) * durs + np.sum(a * b, 1) * durs**2 + np.sum(b * b, 1) * durs**3 / 3
    if hasattr(traj, "snap_integral"):
        np.testing.assert_allclose(traj.snap_integral(), exact, rtol=1e-10)
    errs = []
    for dt in (0.01, 0.001):
        t, pos, snap = sample_trajectory(traj, dt)
        assert pos.shape == snap.shape == (len(t), n, 3) and t[-1] == pytest.approx(2.0)
        out = compute_reward(pos, pos.mean(1), snap, None, None, RewardConfig(dt=dt, snap_scale=1.0), formation_errors=np.zeros(len(t)))
        errs.append(np.max(np.abs(-out["r_s"] - exact) / exact))
    assert errs[1] < 5e-3 and errs[0] / errs[1] > 5


def test_finite_difference_snap_for_flown_samples():
    c = _quintic_coeffs()
    dt = 0.05
    t = sample_times(1.0, dt)
    pos = _poly(c, t, 0)
    fd = snap_from_positions(pos, dt)
    assert fd.shape == (len(t) - 4, 2, 3)
    np.testing.assert_allclose(fd, _poly(c, t[2:-2], 4), rtol=1e-6, atol=1e-6)  # exact for quintics
    cfg = RewardConfig(dt=dt, sample="flown", snap_scale=1.0)
    out = compute_reward(pos, pos.mean(1), None, None, None, cfg, formation_errors=np.zeros(len(t)))
    np.testing.assert_allclose(out["r_s"], -np.sum(fd**2, axis=(0, 2)) * dt)
    assert out["sample"] == "flown"
    assert snap_from_positions(pos[:4], dt).shape == (0, 2, 3)


def test_per_step_templates_and_validation():
    pos, tgt, snap = _episode(2, m=4)
    a = compute_reward(pos, tgt, snap, TEMPLATE, FIELD, formation_error_fn=FE)
    b = compute_reward(pos, tgt, snap, np.broadcast_to(TEMPLATE, pos.shape), FIELD, formation_error_fn=FE)
    np.testing.assert_allclose(a["r_f"], b["r_f"], rtol=1e-12)
    with pytest.raises(ValueError):
        RewardConfig(sample="both")
    with pytest.raises(ValueError):
        RewardConfig(dt=0.0)
    with pytest.raises(ValueError, match="snap_scale"):
        RewardConfig(snap_scale=0.0)
    with pytest.raises(ValueError):
        compute_reward(pos[0], tgt, snap, TEMPLATE, FIELD, formation_error_fn=FE)
    with pytest.raises(ValueError):
        compute_reward(pos, tgt[:2], snap, TEMPLATE, FIELD, formation_error_fn=FE)
    with pytest.raises(ValueError):
        compute_reward(pos, tgt, snap, None, FIELD)
    # exponent clip keeps deep penetration finite
    deep = pos.copy()
    deep[:, 0, 2] = -1e4
    out = compute_reward(deep, tgt, snap, TEMPLATE, None, RewardConfig(ground=True), formation_error_fn=FE)
    assert np.all(np.isfinite(out["total"]))
    np.testing.assert_allclose(out["r_o"][0], -len(pos) * math.exp(20.0) * 0.1)


@pytest.mark.skipif(REAL_FE is None, reason="formation.formation_error not available yet")
def test_default_formation_module_matches_reference():
    pos, tgt, snap = _episode(4, m=3)
    np.testing.assert_allclose(REAL_FE(pos, TEMPLATE), ref_formation_error(pos, TEMPLATE), rtol=1e-10, atol=1e-12)
    try:
        out = compute_reward(pos, tgt, snap, TEMPLATE, FIELD)  # default: lazy import of the formation package
    except ImportError:
        pytest.skip("gym_uav_formation.formation does not export formation_error yet")
    ref = compute_reward(pos, tgt, snap, TEMPLATE, FIELD, formation_error_fn=ref_formation_error)
    np.testing.assert_allclose(out["total"], ref["total"], rtol=1e-10)


def test_size_term_prices_the_size_ratio_alone():
    """r_z: 0 at the template's size whatever its placement and rotation, the same cost for twice and half
    the size (log ratio), growing with the ratio, finite for a collapsed swarm; lambda_z weighs it into total."""
    from gym_uav_formation.rewards import rms_radius, size_term

    rng = np.random.default_rng(3)
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    moved = TEMPLATE @ rot.T + [4.0, -2.0, 1.5]
    assert size_term(np.stack([moved] * 4), TEMPLATE, 0.1) == pytest.approx(0.0, abs=1e-15)
    twice, half = size_term((TEMPLATE * 2.0)[None], TEMPLATE, 0.1), size_term((TEMPLATE * 0.5)[None], TEMPLATE, 0.1)
    assert twice == pytest.approx(half) == pytest.approx(-math.log(2.0) ** 2 * 0.1)
    assert size_term((TEMPLATE * 3.0)[None], TEMPLATE, 0.1) < twice
    collapsed = size_term(np.zeros((1, 5, 3)), TEMPLATE, 0.1)
    assert np.isfinite(collapsed) and collapsed == pytest.approx(-math.log(1e-3 / rms_radius(TEMPLATE)) ** 2 * 0.1)
    assert size_term(np.zeros((2, 1, 3)), np.zeros((1, 3)), 0.1) == 0.0  # one UAV has no size
    pos, tgt, snap = _episode(2)
    base = compute_reward(pos, tgt, snap, TEMPLATE, FIELD, RewardConfig(), formation_error_fn=FE)
    on = compute_reward(pos, tgt, snap, TEMPLATE, FIELD, RewardConfig(lambda_z=0.7), formation_error_fn=FE)
    np.testing.assert_allclose(on["total"] - base["total"], 0.7 * base["r_z"], rtol=1e-12)
    rng.shuffle(pos, axis=1)  # the size does not depend on which UAV is where
    np.testing.assert_allclose(compute_reward(pos, tgt, snap, TEMPLATE, FIELD, RewardConfig(), formation_error_fn=FE)["r_z"],
                               base["r_z"], rtol=1e-12)
