"""Tests for the conflict intensity coefficient (paper eq. 5)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gym_uav_formation.formation import conflict_intensity, formation_gradient, make_shape


def test_parallel_antiparallel_orthogonal():
    v = np.array([[1.0, 2.0, -0.5]])
    assert np.allclose(conflict_intensity(v, 3.0 * v), 0.0)
    assert np.allclose(conflict_intensity(v, -0.1 * v), 1.0)
    assert np.allclose(conflict_intensity([[1.0, 0, 0]], [[0, 5.0, 0]]), 0.5)
    assert np.allclose(conflict_intensity([1.0, 1.0, 0], [1.0, 0, 0]), (1 - np.sqrt(0.5)) / 2)


def test_zero_vectors_are_finite_and_documented_value():
    v = np.array([[0.0, 0, 0], [1.0, 0, 0], [0, 0, 0], [1e-12, 0, 0]])
    g = np.array([[1.0, 0, 0], [0, 0, 0], [0, 0, 0], [1.0, 0, 0]])
    k = conflict_intensity(v, g)
    assert k.shape == (4,) and np.all(np.isfinite(k))
    assert np.all(k == 0.5)
    assert np.all(conflict_intensity(v, g, zero_value=0.0) == 0.0)
    with pytest.raises(ValueError):
        conflict_intensity(v, g, zero_value=2.0)
    with pytest.raises(ValueError):
        conflict_intensity(np.zeros((4, 3)), np.zeros((4, 2)))


def test_batched_shapes_and_with_formation_gradient():
    rng = np.random.default_rng(0)
    tpl = make_shape("ring", 6)
    p = rng.normal(size=(5, 6, 3)) * 3
    g = formation_gradient(p, tpl)
    v = rng.normal(size=(5, 6, 3))
    k = conflict_intensity(v, g)
    assert k.shape == (5, 6)
    for b in range(5):
        for i in range(6):
            c = v[b, i] @ g[b, i] / np.linalg.norm(v[b, i]) / np.linalg.norm(g[b, i])
            assert np.isclose(k[b, i], (1 - c) / 2)
    # at the desired shape the gradient vanishes: the "no information" value
    assert np.allclose(conflict_intensity(v[0], formation_gradient(tpl, tpl)), 0.5)


finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@settings(max_examples=200, deadline=None)
@given(v=arrays(np.float64, (4, 3), elements=finite), g=arrays(np.float64, (4, 3), elements=finite))
def test_range_property(v, g):
    k = conflict_intensity(v, g)
    assert k.shape == (4,)
    assert np.all(np.isfinite(k)) and np.all((k >= 0) & (k <= 1))
    # symmetric in its arguments and invariant to positive rescaling
    assert np.allclose(conflict_intensity(g, v), k)
    assert np.allclose(conflict_intensity(1e3 * v, g), k, atol=1e-12) or np.any(
        np.linalg.norm(v, axis=-1) <= 1e-9)
