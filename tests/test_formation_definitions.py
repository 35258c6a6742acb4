"""Tests for the four formation definitions (position, displacement, distance, graph)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gym_uav_formation.formation import (
    DisplacementDefinition,
    DistanceDefinition,
    FormationDefinition,
    GraphDefinition,
    PositionDefinition,
    formation_error,
    make_definition,
    make_shape,
)

NAMES = ["position", "displacement", "distance", "graph"]
SEEDS = st.integers(0, 2**32 - 1)


def central_fd(fun, p, h=1e-6):
    n = p.size
    eye = np.eye(n).reshape(n, *p.shape) * h
    return ((fun(p[None] + eye) - fun(p[None] - eye)) / (2 * h)).reshape(p.shape)


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def brute_force(name, p, o, target):
    """Pair-loop references for the documented formulas."""
    n = len(p)
    if name == "position":
        return sum(np.sum((p[i] - target - o[i]) ** 2) for i in range(n))
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    if name == "displacement":
        return sum(np.sum(((p[j] - p[i]) - (o[j] - o[i])) ** 2) for i, j in pairs)
    if name == "distance":
        return sum((np.sum((p[j] - p[i]) ** 2) - np.sum((o[j] - o[i]) ** 2)) ** 2 for i, j in pairs)
    return formation_error(p, o)


@settings(max_examples=40, deadline=None)
@given(name=st.sampled_from(NAMES), n=st.integers(2, 20), seed=SEEDS)
def test_gradient_matches_central_differences(name, n, seed):
    rng = np.random.default_rng(seed)
    tpl = rng.normal(size=(n, 3)) * 2
    target = rng.normal(size=3) * 5
    p = target + tpl + rng.normal(size=(n, 3))
    d = make_definition(name, tpl)
    grad = d.gradient(p, target)
    fd = central_fd(lambda q: d.error(q, target), p)
    assert np.linalg.norm(grad - fd) / max(np.linalg.norm(fd), 1e-12) < 1e-5


@pytest.mark.parametrize("name", NAMES)
def test_matches_pairwise_formula(name):
    rng = np.random.default_rng(5)
    tpl, p, target = rng.normal(size=(7, 3)), rng.normal(size=(7, 3)) * 3, rng.normal(size=3)
    np.testing.assert_allclose(make_definition(name, tpl).error(p, target),
                               brute_force(name, p, tpl, target), rtol=1e-10)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("shape,n", [("square", 4), ("arrow", 6), ("word:ICRA", 12), ("sphere", 9)])
def test_zero_at_template(name, shape, n):
    tpl = make_shape(shape, n)
    target = np.array([3.0, -1.0, 2.0])
    d = make_definition(name, tpl)
    f, g = d.error_and_gradient(tpl + target, target)
    assert f < 1e-18 and np.abs(g).max() < 1e-9


# which transformations of the swarm leave each error unchanged
INVARIANT = {
    "position": set(),
    "displacement": {"translation"},
    "distance": {"translation", "rotation"},
    "graph": {"translation", "rotation", "scale"},
}


@settings(max_examples=30, deadline=None)
@given(name=st.sampled_from(NAMES), n=st.integers(3, 16), seed=SEEDS)
def test_invariances(name, n, seed):
    rng = np.random.default_rng(seed)
    tpl = rng.normal(size=(n, 3)) * 2
    d = make_definition(name, tpl)
    p = rng.normal(size=(n, 3)) * 2
    c = p.mean(0)
    moves = {
        "translation": p + rng.normal(size=3) * 5 + 1.0,
        "rotation": (p - c) @ random_rotation(rng).T + c,
        "scale": (p - c) * 2.5 + c,
    }
    f0 = d.error(p)
    for kind, q in moves.items():
        same = np.isclose(d.error(q), f0, rtol=1e-9, atol=1e-12)
        assert same == (kind in INVARIANT[name]), (name, kind)
    if name != "position":  # relative definitions ignore the target
        assert np.isclose(d.error(p, target=[100.0, 0, 0]), f0)


def test_position_uses_target_and_batches():
    rng = np.random.default_rng(2)
    tpl = make_shape("ring", 5)
    d = PositionDefinition(tpl)
    targets = rng.normal(size=(4, 3))
    p = targets[:, None, :] + tpl
    assert np.allclose(d.error(p, targets), 0)
    assert np.allclose(d.error(tpl), 0)
    assert d.error(p, targets).shape == (4,)


@pytest.mark.parametrize("name", NAMES)
def test_batch_agrees_with_loop(name):
    rng = np.random.default_rng(9)
    tpl = rng.normal(size=(6, 3))
    d = make_definition(name, tpl)
    p = rng.normal(size=(3, 2, 6, 3))
    t = rng.normal(size=(3, 2, 3))
    f, g = d.error_and_gradient(p, t)
    assert f.shape == (3, 2) and g.shape == (3, 2, 6, 3)
    for idx in np.ndindex(3, 2):
        np.testing.assert_allclose(f[idx], d.error(p[idx], t[idx]), rtol=1e-12)
        np.testing.assert_allclose(g[idx], d.gradient(p[idx], t[idx]), rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("name", NAMES)
def test_coincident_uavs_finite(name):
    d = make_definition(name, make_shape("square", 4))
    f, g = d.error_and_gradient(np.zeros((4, 3)))
    assert np.isfinite(f) and np.all(np.isfinite(g))


def test_factory_and_classes():
    tpl = make_shape("triangle", 3)
    kinds = {"position": PositionDefinition, "displacement": DisplacementDefinition,
             "distance": DistanceDefinition, "graph": GraphDefinition, "LAPLACIAN": GraphDefinition}
    for name, cls in kinds.items():
        d = make_definition(name, tpl)
        assert isinstance(d, cls) and isinstance(d, FormationDefinition)
        assert d.n_agents == 3
        d2 = d.with_template(make_shape("line", 3))
        assert type(d2) is cls and d2.error(make_shape("line", 3)) < 1e-18
    with pytest.raises(ValueError, match="unknown"):
        make_definition("bearing", tpl)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        make_definition("graph", np.zeros((3, 2)))
    with pytest.raises(ValueError, match="finite"):
        make_definition("distance", [[0, 0, np.nan]])
    with pytest.raises(ValueError, match="shape"):
        make_definition("position", tpl).error(np.zeros((4, 3)))
