"""Tests for the formation size error and its gradient (gym_uav_formation.formation.size)."""

import math

import numpy as np
import pytest

from gym_uav_formation.formation import make_shape, rms_radius, size_error, size_error_and_gradient
from gym_uav_formation.rewards import size_term


def central_fd(fun, p, h=1e-6):
    n = p.size
    eye = np.eye(n).reshape(n, *p.shape) * h
    return ((fun(p[None] + eye) - fun(p[None] - eye)) / (2 * h)).reshape(p.shape)


@pytest.mark.parametrize("n", [2, 4, 6, 9])
def test_gradient_matches_finite_differences(n):
    rng = np.random.default_rng(n)
    p = rng.normal(size=(n, 3)) * 3 + 10
    tpl = make_shape("ring", n)
    _, grad = size_error_and_gradient(p, tpl)
    np.testing.assert_allclose(grad, central_fd(lambda q: size_error(q, tpl), p), rtol=1e-6, atol=1e-9)


def test_against_a_direct_loop():
    rng = np.random.default_rng(1)
    p, tpl = rng.normal(size=(5, 3)) * 4, rng.normal(size=(5, 3))
    c, ct = p.mean(axis=0), tpl.mean(axis=0)
    r = math.sqrt(sum(float(np.dot(x - c, x - c)) for x in p) / 5)
    r0 = math.sqrt(sum(float(np.dot(x - ct, x - ct)) for x in tpl) / 5)
    z, grad = size_error_and_gradient(p, tpl)
    assert z == pytest.approx(math.log(r / r0) ** 2, rel=1e-12)
    for i in range(5):
        np.testing.assert_allclose(grad[i], 2 * math.log(r / r0) * (p[i] - c) / (5 * r * r), rtol=1e-12)


def test_invariances_and_symmetry():
    rng = np.random.default_rng(2)
    tpl = make_shape("square", 4)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    moved = tpl @ q.T + rng.normal(size=3) * 20  # the template's size, rotated and moved
    z, grad = size_error_and_gradient(moved, tpl)
    assert z == pytest.approx(0.0, abs=1e-20) and np.allclose(grad, 0.0)
    assert size_error(2 * tpl, tpl) == pytest.approx(size_error(0.5 * tpl, tpl))  # twice and half cost the same
    p = rng.normal(size=(6, 3)) * 5
    _, g = size_error_and_gradient(p, make_shape("ring", 6))
    np.testing.assert_allclose(g.sum(axis=0), 0.0, atol=1e-12)  # translation invariance
    rel = p - p.mean(axis=0)
    np.testing.assert_allclose(np.cross(g, rel), 0.0, atol=1e-12)  # radial
    # too large: the gradient points outward, so descending it draws the swarm in
    assert np.all(np.einsum("nd,nd->n", size_error_and_gradient(3 * make_shape("ring", 6), make_shape("ring", 6))[1],
                            3 * make_shape("ring", 6)) > 0)


def test_batched_and_per_sample_templates():
    rng = np.random.default_rng(3)
    p = rng.normal(size=(7, 4, 3)) * 3
    tpl = make_shape("square", 4)
    z, g = size_error_and_gradient(p, tpl)
    assert z.shape == (7,) and g.shape == (7, 4, 3)
    for k in range(7):
        zk, gk = size_error_and_gradient(p[k], tpl)
        assert z[k] == pytest.approx(float(zk)) and np.allclose(g[k], gk)
    z2, _ = size_error_and_gradient(p, np.broadcast_to(tpl, p.shape))
    np.testing.assert_allclose(z2, z)


def test_degenerate_swarms_and_templates():
    tpl = make_shape("ring", 4)
    collapsed = np.ones((4, 3))
    z, g = size_error_and_gradient(collapsed, tpl)
    assert np.isfinite(z) and z == pytest.approx(math.log(1e-3 / float(rms_radius(tpl))) ** 2) and np.all(g == 0)
    z, g = size_error_and_gradient(np.random.default_rng(4).normal(size=(4, 3)), np.zeros((4, 3)))
    assert z == 0.0 and np.all(g == 0)


def test_reward_size_term_integrates_the_error():
    rng = np.random.default_rng(5)
    p = rng.normal(size=(10, 6, 3)) * 4
    tpl = make_shape("ring", 6)
    assert size_term(p, tpl, 0.1) == pytest.approx(-0.1 * float(size_error(p, tpl).sum()))
