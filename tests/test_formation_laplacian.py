"""Tests for the graph-Laplacian formation metric (paper eq. 1-2)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gym_uav_formation.formation import (
    DEGREE_EPS,
    DesiredLaplacian,
    adjacency,
    formation_error,
    formation_error_and_gradient,
    formation_error_percent,
    formation_gradient,
    laplacian,
    make_shape,
)

SEEDS = st.integers(0, 2**32 - 1)


def central_fd(fun, p, h=1e-6):
    """Central finite differences of a scalar function of an (N, 3) array, batched."""
    n = p.size
    eye = np.eye(n).reshape(n, *p.shape) * h
    plus = fun(p[None] + eye)
    minus = fun(p[None] - eye)
    return ((plus - minus) / (2 * h)).reshape(p.shape)


def random_swarm(rng, n, scale=3.0):
    return rng.normal(size=(n, 3)) * scale + rng.normal(size=3) * 10


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def reference_laplacian(p):
    """Loop-based reference of eq. 1 with the documented regularization."""
    n = len(p)
    a = np.array([[np.sum((p[i] - p[j]) ** 2) for j in range(n)] for i in range(n)])
    d = a.sum(1)
    s = np.array([1 / np.sqrt(x) if x > DEGREE_EPS else 0.0 for x in d])
    return np.eye(n) - np.diag(s) @ a @ np.diag(s)


@settings(max_examples=30, deadline=None)
@given(n=st.integers(3, 32), seed=SEEDS)
def test_gradient_matches_central_differences(n, seed):
    rng = np.random.default_rng(seed)
    p = random_swarm(rng, n)
    tpl = random_swarm(rng, n, scale=2.0)
    grad = formation_gradient(p, tpl)
    des = DesiredLaplacian.from_template(tpl)
    fd = central_fd(lambda q: formation_error(q, des), p)
    rel = np.linalg.norm(grad - fd) / max(np.linalg.norm(fd), 1e-12)
    assert rel < 1e-5


@settings(max_examples=20, deadline=None)
@given(n=st.integers(3, 24), seed=SEEDS)
def test_gradient_symmetries(n, seed):
    """Invariances imply sum_i g_i = 0, sum_i p_i x g_i = 0 and sum_i p_i . g_i = 0."""
    rng = np.random.default_rng(seed)
    p = random_swarm(rng, n)
    g = formation_gradient(p, random_swarm(rng, n))
    scale = np.linalg.norm(g) * np.linalg.norm(p)
    assert np.allclose(g.sum(0), 0, atol=1e-9 * np.linalg.norm(g))
    assert np.allclose(np.cross(p, g).sum(0), 0, atol=1e-9 * scale)
    assert abs(np.sum(p * g)) < 1e-9 * scale


def test_laplacian_matches_loop_reference():
    rng = np.random.default_rng(1)
    for n in (1, 2, 3, 7, 16):
        p = random_swarm(rng, n)
        lap = laplacian(p)
        np.testing.assert_allclose(lap, reference_laplacian(p), atol=1e-12)
        np.testing.assert_allclose(lap, lap.T)
        np.testing.assert_allclose(np.diag(lap), 1.0)
    a = adjacency(p)
    assert np.all(np.diag(a) == 0)
    np.testing.assert_allclose(a[0, 1], np.sum((p[0] - p[1]) ** 2))


@settings(max_examples=25, deadline=None)
@given(n=st.integers(3, 32), seed=SEEDS, scale=st.floats(0.01, 100.0))
def test_error_invariant_to_similarity_transforms(n, seed, scale):
    rng = np.random.default_rng(seed)
    p = random_swarm(rng, n)
    tpl = random_swarm(rng, n)
    f0 = formation_error(p, tpl)
    rot = random_rotation(rng)
    shift = rng.normal(size=3) * 50
    np.testing.assert_allclose(formation_error(p + shift, tpl), f0, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(formation_error(p @ rot.T, tpl), f0, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(formation_error(scale * p, tpl), f0, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(formation_error(-p, tpl), f0, rtol=1e-9, atol=1e-12)  # reflection


@settings(max_examples=25, deadline=None)
@given(n=st.integers(2, 32), seed=SEEDS, scale=st.floats(0.01, 100.0))
def test_zero_at_desired_shape_after_similarity(n, seed, scale):
    rng = np.random.default_rng(seed)
    tpl = random_swarm(rng, n)
    p = scale * tpl @ random_rotation(rng).T + rng.normal(size=3) * 20
    f, g = formation_error_and_gradient(p, tpl)
    assert f < 1e-20
    assert np.abs(g).max() < 1e-9
    assert formation_error_percent(p, tpl) < 1e-18
    assert 0 <= formation_error_percent(rng.normal(size=(n, 3)), tpl) <= 400


@pytest.mark.parametrize("name,n", [("ring", 6), ("square", 4), ("arrow", 5), ("word:ICRA", 12)])
def test_zero_at_library_shapes(name, n):
    tpl = make_shape(name, n)
    assert formation_error(tpl + [5.0, -3.0, 10.0], tpl) < 1e-20


def test_percent_normalization():
    rng = np.random.default_rng(3)
    p, tpl = random_swarm(rng, 6), random_swarm(rng, 6)
    lap_des = laplacian(tpl)
    expected = 100 * formation_error(p, tpl) / np.sum(lap_des**2)
    np.testing.assert_allclose(formation_error_percent(p, tpl), expected)
    # the norm is at least N (unit diagonal), so the ratio is always defined
    assert DesiredLaplacian.from_template(tpl).norm_sq >= 6


@pytest.mark.parametrize("n", [1, 2, 5, 12])
def test_coincident_uavs_are_finite(n):
    rng = np.random.default_rng(n)
    tpl = random_swarm(rng, n)
    collapsed = np.full((n, 3), 4.2)
    f, g = formation_error_and_gradient(collapsed, tpl)
    assert np.isfinite(f) and np.all(np.isfinite(g))
    np.testing.assert_allclose(laplacian(collapsed), np.eye(n))
    np.testing.assert_allclose(f, np.sum((np.eye(n) - laplacian(tpl)) ** 2))
    assert np.all(g == 0)
    assert np.isfinite(formation_error_percent(collapsed, tpl))
    # nearly collapsed (below the micrometre threshold) and partially coincident swarms
    tiny = collapsed + rng.normal(size=(n, 3)) * 1e-9
    assert np.all(np.isfinite(formation_gradient(tiny, tpl)))
    if n >= 3:
        pair = random_swarm(rng, n)
        pair[1] = pair[0]
        f2, g2 = formation_error_and_gradient(pair, tpl)
        assert np.isfinite(f2) and np.all(np.isfinite(g2))
    # a collapsed template is allowed too (L_des = I)
    assert np.isfinite(formation_error(random_swarm(rng, n), collapsed))


def test_batch_dims_agree_with_loop():
    rng = np.random.default_rng(7)
    n = 9
    p = rng.normal(size=(4, 3, n, 3)) * 3
    tpl = random_swarm(rng, n)
    f, g = formation_error_and_gradient(p, tpl)
    assert f.shape == (4, 3) and g.shape == (4, 3, n, 3)
    assert laplacian(p).shape == (4, 3, n, n)
    for idx in np.ndindex(4, 3):
        fi, gi = formation_error_and_gradient(p[idx], tpl)
        np.testing.assert_allclose(f[idx], fi, rtol=1e-12)
        np.testing.assert_allclose(g[idx], gi, rtol=1e-10, atol=1e-14)
    # batched templates broadcast against batched positions
    tpls = rng.normal(size=(3, n, 3))
    fb = formation_error(p, tpls)
    assert fb.shape == (4, 3)
    np.testing.assert_allclose(fb[2, 1], formation_error(p[2, 1], tpls[1]))
    np.testing.assert_allclose(formation_error_percent(p, tpls)[0, 2],
                               formation_error_percent(p[0, 2], tpls[2]))


def test_desired_laplacian_precomputed_equals_template():
    rng = np.random.default_rng(11)
    p, tpl = random_swarm(rng, 8), random_swarm(rng, 8)
    des = DesiredLaplacian.from_laplacian(laplacian(tpl))
    np.testing.assert_allclose(formation_error(p, des), formation_error(p, tpl))
    np.testing.assert_allclose(formation_gradient(p, des), formation_gradient(p, tpl))
    assert des.n_agents == 8
    assert not des.laplacian.flags.writeable


def test_bad_inputs():
    rng = np.random.default_rng(0)
    p = random_swarm(rng, 5)
    with pytest.raises(ValueError, match="N=5"):
        formation_error(p, random_swarm(rng, 4))
    with pytest.raises(ValueError, match="DesiredLaplacian"):
        formation_error(p, np.eye(5))  # a raw (N, N) matrix is refused: ambiguous for N = 3
    with pytest.raises(ValueError, match="finite"):
        formation_error(np.full((5, 3), np.nan), p)
    with pytest.raises(ValueError):
        laplacian(np.zeros(3))
    with pytest.raises(ValueError):
        DesiredLaplacian(np.zeros((3, 4)))
