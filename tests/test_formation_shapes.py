"""Tests for the formation shape library and schedules."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gym_uav_formation.formation import (
    LETTERS,
    FormationSchedule,
    arrow,
    available_shapes,
    custom,
    grid,
    line_horizontal,
    line_vertical,
    make_shape,
    polygon,
    ring,
    sphere,
    square,
    tetrahedron,
    triangle,
    word,
)
from gym_uav_formation.formation.laplacian import DesiredLaplacian


def min_pairwise(p):
    if len(p) < 2:
        return np.inf
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)
    d[np.diag_indices(len(p))] = np.inf
    return d.min()


def check_template(p, n):
    assert isinstance(p, np.ndarray) and p.dtype == np.float64
    assert p.shape == (n, 3)
    assert np.all(np.isfinite(p))
    np.testing.assert_allclose(p.mean(0), 0.0, atol=1e-9)
    assert min_pairwise(p) > 1e-6


ANY_N = ["ring", "circle", "square", "triangle", "hexagon", "arrow", "line", "line_horizontal",
         "line_vertical", "hline", "vline", "column", "grid", "sphere"]


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(ANY_N), n=st.integers(1, 40), spacing=st.floats(0.2, 10.0))
def test_any_n_shapes(name, n, spacing):
    check_template(make_shape(name, n, spacing=spacing), n)


@pytest.mark.parametrize("name,n", [("tetrahedron", 4), ("octahedron", 6), ("cube", 8),
                                    ("cube", 27), ("polygon", 10)])
def test_fixed_n_shapes(name, n):
    kw = {"sides": 5} if name == "polygon" else {}
    check_template(make_shape(name, n, **kw), n)


def test_spacing_meaning():
    assert np.isclose(min_pairwise(ring(6, spacing=3.0)), 3.0)
    assert np.isclose(np.linalg.norm(ring(6, 3.0)[0]), 3.0)  # hexagonal ring: radius = chord
    sq = square(4, spacing=2.5)
    assert np.allclose(np.sort(np.abs(sq[:, :2]).ravel()), 1.25)  # corners, side 2.5
    assert np.allclose(np.linalg.norm(sq[0] - sq[1]), 2.5)
    tri = triangle(3, 2.0)
    d = np.linalg.norm(tri[:, None] - tri[None], axis=-1)
    assert np.allclose(d[np.triu_indices(3, 1)], 2.0)
    assert np.argmax(tri[:, 0]) == 0 and np.isclose(tri[0, 1], 0)  # vertex forward
    tet = tetrahedron(4, 1.5)
    d = np.linalg.norm(tet[:, None] - tet[None], axis=-1)
    assert np.allclose(d[np.triu_indices(4, 1)], 1.5)
    assert np.isclose(min_pairwise(sphere(20, 1.7)), 1.7)
    assert np.isclose(min_pairwise(grid(9, 0.8)), 0.8)


def test_polygon_points_on_vertices_and_perimeter():
    p = square(8, spacing=1.0)  # side 2: corners plus edge midpoints
    assert np.allclose(np.abs(p[:, :2]).max(1), 1.0)
    assert np.isclose(min_pairwise(p), 1.0)
    hexa = make_shape("hexagon", 12, spacing=1.0)  # side 2 = circumradius
    r = np.linalg.norm(hexa[:, :2], axis=1)
    assert np.allclose(np.sort(r), [np.sqrt(3)] * 6 + [2.0] * 6)
    # N not a multiple of the sides: consecutive perimeter points stay `spacing` apart
    # along the outline, so no chord is longer than the spacing
    p5 = polygon(7, 4, 1.0, angle=np.pi / 4)
    chords = np.linalg.norm(np.diff(np.vstack([p5, p5[:1]]), axis=0), axis=1)
    assert np.all(chords <= 1.0 + 1e-12) and np.all(chords > 0.5)


def test_lines_and_planes():
    h = line_horizontal(5, 2.0)
    assert np.all(h[:, [0, 2]] == 0) and np.allclose(np.diff(h[:, 1]), 2.0)
    v = line_vertical(4, 1.0)
    assert np.all(v[:, :2] == 0) and np.allclose(np.diff(v[:, 2]), 1.0)
    assert np.all(ring(7)[:, 2] == 0)
    assert np.all(ring(7, plane="yz")[:, 0] == 0)
    assert np.all(word("ICRA", 12)[:, 2] == 0)
    assert np.all(word("ICRA", 12, plane="xz")[:, 1] == 0)
    with pytest.raises(ValueError, match="plane"):
        ring(5, plane="ab")


def test_arrow_points_forward():
    for n in (3, 4, 5, 6, 9):
        a = arrow(n)
        check_template(a, n)
        assert np.argmax(a[:, 0]) == 0  # tip is the most forward UAV
        np.testing.assert_allclose(np.sort(a[:, 1]), np.sort(-a[:, 1]), atol=1e-12)  # symmetric


@pytest.mark.parametrize("n", [12, 18])
def test_word_icra(n):
    p = word("ICRA", n)
    check_template(p, n)
    assert np.all(p[:, 2] == 0)
    # letters are laid out left to right along +x: the I is the leftmost cluster
    assert np.argmin(p[:, 0]) < 3
    assert np.allclose(make_shape("word:ICRA", n), p)
    assert np.allclose(make_shape("word", n, text="icra"), p)
    h = word("ICRA", n, height=3.0)
    assert np.isclose(np.ptp(h[:, 1]), 3.0)


def test_every_letter_many_n():
    for ch in LETTERS:
        for n in (1, 2, 3, 5, 8, 13, 21):
            check_template(word(ch, n), n)
    for n in range(11, 60):
        check_template(word("HELLO WORLD", n), n)
        check_template(word("QUIZ", n), n)


def test_custom_validation():
    pts = [[0, 0, 0], [1, 0, 0], [0, 2, 0]]
    c = custom(pts)
    check_template(c, 3)
    assert np.allclose(custom(pts, center=False), pts)
    assert custom([[0, 0], [1, 1]]).shape == (2, 3)
    with pytest.raises(ValueError, match="shape"):
        custom([[0, 0, 0, 0]])
    with pytest.raises(ValueError, match="shape"):
        custom([1, 2, 3])
    with pytest.raises(ValueError, match="finite"):
        custom([[0, 0, np.nan], [1, 0, 0]])
    with pytest.raises(ValueError, match="finite"):
        custom([[0, 0, np.inf], [1, 0, 0]])
    with pytest.raises(ValueError, match="coincide"):
        custom([[0, 0, 0], [1, 0, 0], [0, 0, 0]])
    with pytest.raises(ValueError):
        custom([["a", "b", "c"]])


def test_registry_errors():
    assert "ring" in available_shapes() and "tetrahedron" in available_shapes()
    with pytest.raises(ValueError, match="unknown shape"):
        make_shape("dodecagonal-star", 5)
    with pytest.raises(ValueError, match="n=4"):
        make_shape("tetrahedron", 5)
    with pytest.raises(ValueError, match="n=6"):
        make_shape("octahedron", 4)
    with pytest.raises(ValueError, match="perfect cube"):
        make_shape("cube", 9)
    with pytest.raises(ValueError, match="at least 4"):
        make_shape("word:ICRA", 3)
    with pytest.raises(ValueError, match="cannot draw"):
        word("ICRA!", 12)
    with pytest.raises(ValueError, match=">= 1"):
        make_shape("ring", 0)
    with pytest.raises(ValueError, match="integer"):
        make_shape("ring", 2.5)
    with pytest.raises(ValueError, match="spacing"):
        ring(4, spacing=-1.0)
    with pytest.raises(ValueError, match="sides"):
        polygon(4, 2)


def test_schedule_square_to_arrow():
    sched = FormationSchedule.from_names([(0.0, "square"), (20.0, "arrow")], 4)
    assert len(sched) == 2 and sched.n_agents == 4
    np.testing.assert_array_equal(sched.switch_times, [20.0])
    np.testing.assert_allclose(sched.template_at(0.0), square(4))
    np.testing.assert_allclose(sched.template_at(19.999), square(4))
    np.testing.assert_allclose(sched.template_at(20.0), arrow(4))
    np.testing.assert_allclose(sched(1e6), arrow(4))
    np.testing.assert_allclose(sched.template_at(-5.0), square(4))  # before first: first entry
    assert sched.index_at(20.0) == 1
    des = sched.desired_at(25.0)
    assert isinstance(des, DesiredLaplacian) and des is sched.desired_at(30.0)
    with pytest.raises(ValueError):
        sched.template_at(0.0)[0, 0] = 1.0  # templates are read-only


def test_schedule_validation():
    sq = square(4)
    with pytest.raises(ValueError, match="at least one"):
        FormationSchedule([])
    with pytest.raises(ValueError, match="increasing"):
        FormationSchedule([(0.0, sq), (10.0, sq), (10.0, sq)])
    with pytest.raises(ValueError, match="increasing"):
        FormationSchedule([(5.0, sq), (1.0, sq)])
    with pytest.raises(ValueError, match="finite"):
        FormationSchedule([(np.nan, sq)])
    with pytest.raises(ValueError, match="same N"):
        FormationSchedule([(0.0, sq), (1.0, ring(5))])
    with pytest.raises(ValueError, match="pairs"):
        FormationSchedule([(0.0,)])
    with pytest.raises(ValueError, match="NaN"):
        FormationSchedule([(0.0, sq)]).index_at(float("nan"))
