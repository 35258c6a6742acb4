"""Formation shape library: ``(N, 3)`` offset templates in metres, centred on the origin.

Conventions
-----------
* Axes follow the rest of the package: ``x`` forward (direction of travel / heading),
  ``y`` lateral (left), ``z`` up.
* Every template is shifted so that its centroid is exactly the origin (up to rounding), so
  ``target + template`` places the swarm's centroid on the target.
* Size is set by ``spacing`` (metres, default :data:`DEFAULT_SPACING` = 2.0 m, about the
  inter-UAV distance of the paper's experiments). Its meaning per shape:

  - outline shapes (``ring``, polygons, block letters): arc length between neighbouring UAVs
    along the outline (for ``ring`` the chord between neighbours);
  - lattices (``line``, ``grid``, ``cube``) and the ``arrow``: the lattice pitch / the step
    along each arm;
  - polyhedra (``tetrahedron``, ``octahedron``): the edge length;
  - ``sphere``: the minimum distance between any two UAVs.

* Planar shapes lie in the horizontal ``x-y`` plane by default (seen from above, as in the
  paper's Fig. 1); ``plane="yz"`` (a wall facing the direction of travel) or ``"xz"`` put them
  upright. In a plane ``"ab"`` the shape's first drawing coordinate goes along ``a`` and the
  second along ``b``: for ``"xy"`` text reads along ``+x`` with letters pointing up ``+y``.
* Points on polygon outlines are spread evenly by arc length, starting at a vertex, so they
  sit on the vertices whenever ``N`` is a multiple of the number of sides.

Shapes accept any ``N >= 1`` unless stated (``tetrahedron`` needs exactly 4, ``octahedron``
exactly 6, ``cube`` a perfect cube ``N = m^3``; ``word`` at least one UAV per letter).
:func:`make_shape` raises ``ValueError`` for unknown names or impossible ``N``.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from typing import Callable, Sequence, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "DEFAULT_SPACING",
    "PLANES",
    "ring",
    "circle",
    "polygon",
    "square",
    "triangle",
    "hexagon",
    "arrow",
    "line",
    "line_horizontal",
    "line_vertical",
    "grid",
    "tetrahedron",
    "octahedron",
    "cube",
    "sphere",
    "word",
    "LETTERS",
    "custom",
    "make_shape",
    "register_shape",
    "available_shapes",
    "FormationSchedule",
]

#: Default neighbour spacing in metres.
DEFAULT_SPACING: float = 2.0

#: Supported planes for planar shapes and the axes they map the 2-D drawing coordinates to.
PLANES: dict[str, tuple[int, int]] = {"xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}


# --------------------------------------------------------------------------- helpers
def _check_n(n: int, minimum: int = 1) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise ValueError(f"n must be an integer, got {n!r}")
    if n < minimum:
        raise ValueError(f"n must be >= {minimum}, got {n}")
    return int(n)


def _check_pos(value: float, name: str) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive finite number (metres), got {value}")
    return value


def _embed(uv: NDArray[np.float64], plane: str) -> NDArray[np.float64]:
    if plane not in PLANES:
        raise ValueError(f"plane must be one of {sorted(PLANES)}, got {plane!r}")
    a, b = PLANES[plane]
    out = np.zeros((uv.shape[0], 3))
    out[:, a] = uv[:, 0]
    out[:, b] = uv[:, 1]
    return out


def _centre(points: NDArray[np.float64]) -> NDArray[np.float64]:
    points = np.asarray(points, dtype=np.float64)
    return points - points.mean(axis=0)


def _sample_polyline(vertices: NDArray[np.float64], m: int, kind: str) -> NDArray[np.float64]:
    """Sample ``m`` points evenly by arc length along a polyline.

    ``kind``: ``"open"`` (both ends included), ``"closed"`` (a loop, start vertex included),
    ``"inner"`` (both ends excluded, midpoints of ``m`` equal pieces) or ``"tail"`` (start
    excluded, end included).
    """
    v = np.asarray(vertices, dtype=np.float64)
    if kind == "closed":
        v = np.vstack([v, v[:1]])
    seg = np.linalg.norm(np.diff(v, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    total = cum[-1]
    if m <= 0:
        return np.zeros((0, v.shape[1]))
    k = np.arange(m, dtype=np.float64)
    if kind == "open":
        s = k * total / (m - 1) if m > 1 else np.array([0.5 * total])
    elif kind == "closed":
        s = k * total / m
    elif kind == "inner":
        s = (k + 0.5) * total / m
    elif kind == "tail":
        s = (k + 1.0) * total / m
    else:  # pragma: no cover - internal
        raise ValueError(kind)
    return np.stack([np.interp(s, cum, v[:, j]) for j in range(v.shape[1])], axis=1)


def _sample_polyline_corners(
    vertices: NDArray[np.float64], m: int, kind: str
) -> NDArray[np.float64]:
    """Like :func:`_sample_polyline`, but for ``"open"``/``"closed"`` strokes with at least as
    many points as vertices, put one point on every vertex first and share the rest among
    the segments in proportion to their length (evenly spaced inside each segment)."""
    v = np.asarray(vertices, dtype=np.float64)
    if kind not in ("open", "closed") or m < len(v):
        return _sample_polyline(v, m, kind)
    ends = np.vstack([v[1:], v[:1]]) if kind == "closed" else v[1:]
    starts = v[: len(ends)]
    seg = np.linalg.norm(ends - starts, axis=1)
    extra = _allocate(m - len(v), seg, [0] * len(seg)) if m > len(v) else [0] * len(seg)
    pts = [v]
    for a, b, c in zip(starts, ends, extra):
        frac = np.arange(1, c + 1, dtype=np.float64)[:, None] / (c + 1)
        pts.append(a + frac * (b - a))
    return np.vstack(pts)


def _polyline_length(vertices: Sequence[Sequence[float]], kind: str) -> float:
    v = np.asarray(vertices, dtype=np.float64)
    if kind == "closed":
        v = np.vstack([v, v[:1]])
    return float(np.linalg.norm(np.diff(v, axis=0), axis=1).sum())


def _allocate(total: int, weights: Sequence[float], minimum: Sequence[int]) -> list[int]:
    """Split ``total`` into integers proportional to ``weights`` with per-item minimums."""
    w = np.asarray(weights, dtype=np.float64)
    mins = np.asarray(minimum, dtype=np.int64)
    if total < mins.sum():
        raise ValueError("not enough points")
    ideal = total * w / w.sum()
    alloc = np.maximum(mins, np.floor(ideal).astype(np.int64))
    while alloc.sum() > total:
        excess = np.where(alloc > mins, alloc - ideal, -np.inf)
        alloc[int(np.argmax(excess))] -= 1
    while alloc.sum() < total:
        alloc[int(np.argmax(ideal - alloc))] += 1
    return alloc.tolist()


# --------------------------------------------------------------------------- planar shapes
def ring(n: int, spacing: float = DEFAULT_SPACING, plane: str = "xy") -> NDArray[np.float64]:
    """``n`` UAVs evenly on a circle, the first one at the front (``+x`` in ``"xy"``).

    Args:
        n: number of UAVs (``>= 1``; ``n = 1`` gives the origin).
        spacing: chord between neighbouring UAVs in metres, i.e. radius
            ``spacing / (2 sin(pi / n))`` (default 2 m: with 6 UAVs a 2 m radius).
        plane: ``"xy"`` (default, horizontal), ``"xz"`` or ``"yz"``.

    Returns:
        ``(n, 3)`` template in metres, centroid at the origin.
    """
    n = _check_n(n)
    spacing = _check_pos(spacing, "spacing")
    if n == 1:
        return np.zeros((1, 3))
    radius = spacing / (2.0 * math.sin(math.pi / n))
    ang = 2.0 * np.pi * np.arange(n) / n
    return _centre(_embed(radius * np.stack([np.cos(ang), np.sin(ang)], axis=1), plane))


circle = ring


def polygon(
    n: int,
    sides: int,
    spacing: float = DEFAULT_SPACING,
    plane: str = "xy",
    angle: float = 0.0,
) -> NDArray[np.float64]:
    """``n`` UAVs spread evenly along the perimeter of a regular ``sides``-gon.

    Args:
        n: number of UAVs (``>= 1``). The first UAV sits on a vertex; every vertex is occupied
            when ``n`` is a multiple of ``sides``.
        sides: number of polygon sides (``>= 3``).
        spacing: arc length between neighbouring UAVs along the perimeter, metres
            (side length ``= n * spacing / sides``).
        plane: ``"xy"`` (default), ``"xz"`` or ``"yz"``.
        angle: direction of the first vertex from the centre, radians (0 = ``+x``).

    Returns:
        ``(n, 3)`` template in metres, centroid at the origin.
    """
    n = _check_n(n)
    if isinstance(sides, bool) or not isinstance(sides, (int, np.integer)) or sides < 3:
        raise ValueError(f"sides must be an integer >= 3, got {sides!r}")
    spacing = _check_pos(spacing, "spacing")
    side = n * spacing / sides
    radius = side / (2.0 * math.sin(math.pi / sides))
    ang = angle + 2.0 * np.pi * np.arange(sides) / sides
    verts = radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    return _centre(_embed(_sample_polyline(verts, n, "closed"), plane))


def square(n: int = 4, spacing: float = DEFAULT_SPACING, plane: str = "xy") -> NDArray[np.float64]:
    """Axis-aligned square outline; ``n = 4`` puts one UAV per corner with side ``spacing``.

    See :func:`polygon` for the arguments (perimeter ``= n * spacing``).
    """
    return polygon(n, 4, spacing, plane, angle=math.pi / 4)


def triangle(
    n: int = 3, spacing: float = DEFAULT_SPACING, plane: str = "xy"
) -> NDArray[np.float64]:
    """Equilateral triangle outline with a vertex at the front (``+x``); ``n = 3``: corners.

    See :func:`polygon` for the arguments (perimeter ``= n * spacing``).
    """
    return polygon(n, 3, spacing, plane, angle=0.0)


def hexagon(
    n: int = 6, spacing: float = DEFAULT_SPACING, plane: str = "xy"
) -> NDArray[np.float64]:
    """Regular hexagon outline with a vertex at the front; ``n = 6``: corners.

    See :func:`polygon` for the arguments (perimeter ``= n * spacing``).
    """
    return polygon(n, 6, spacing, plane, angle=0.0)


def arrow(
    n: int,
    spacing: float = DEFAULT_SPACING,
    plane: str = "xy",
    sweep_deg: float = 45.0,
) -> NDArray[np.float64]:
    """Arrow (V formation with a leader) pointing forward (``+x`` in ``"xy"``).

    One UAV at the tip, ``k = (n - 1) // 2`` UAVs on each swept-back arm at steps of
    ``spacing`` from the tip, and, when ``n`` is even, one more UAV on the shaft ``spacing``
    behind the tip (so ``n = 4`` is tip, two wings and a tail).

    Args:
        n: number of UAVs (``>= 1``).
        spacing: step along each arm and tip-to-tail distance, metres.
        plane: ``"xy"`` (default), ``"xz"`` or ``"yz"``.
        sweep_deg: angle of each arm from the backward axis, degrees, in ``(0, 90]``.

    Returns:
        ``(n, 3)`` template in metres, centroid at the origin.
    """
    n = _check_n(n)
    spacing = _check_pos(spacing, "spacing")
    if not 0.0 < sweep_deg <= 90.0:
        raise ValueError(f"sweep_deg must be in (0, 90], got {sweep_deg}")
    k = (n - 1) // 2
    sweep = math.radians(sweep_deg)
    steps = spacing * np.arange(1, k + 1, dtype=np.float64)
    back = -steps * math.cos(sweep)
    side = steps * math.sin(sweep)
    pts = [np.zeros((1, 2)), np.stack([back, side], 1), np.stack([back, -side], 1)]
    if (n - 1) % 2:
        pts.append(np.array([[-spacing, 0.0]]))
    return _centre(_embed(np.vstack(pts), plane))


_AXES = {"x": 0, "y": 1, "z": 2}


def line(n: int, spacing: float = DEFAULT_SPACING, axis: str = "y") -> NDArray[np.float64]:
    """``n`` UAVs on a straight line along ``axis`` (``"x"``: in trail, ``"y"``: abreast,
    ``"z"``: stacked), ``spacing`` metres apart, centred on the origin."""
    n = _check_n(n)
    spacing = _check_pos(spacing, "spacing")
    if axis not in _AXES:
        raise ValueError(f"axis must be 'x', 'y' or 'z', got {axis!r}")
    out = np.zeros((n, 3))
    out[:, _AXES[axis]] = spacing * (np.arange(n) - 0.5 * (n - 1))
    return out


def line_horizontal(n: int, spacing: float = DEFAULT_SPACING) -> NDArray[np.float64]:
    """Horizontal line abreast: along ``y`` (lateral), ``spacing`` metres apart."""
    return line(n, spacing, "y")


def line_vertical(n: int, spacing: float = DEFAULT_SPACING) -> NDArray[np.float64]:
    """Vertical line: stacked along ``z``, ``spacing`` metres apart."""
    return line(n, spacing, "z")


def grid(
    n: int,
    spacing: float = DEFAULT_SPACING,
    cols: int | None = None,
    plane: str = "xy",
) -> NDArray[np.float64]:
    """Rectangular lattice filled row by row (the last row may be partial).

    Args:
        n: number of UAVs (``>= 1``).
        spacing: lattice pitch, metres.
        cols: UAVs per row along the plane's first axis (default ``ceil(sqrt(n))``).
        plane: ``"xy"`` (default), ``"xz"`` or ``"yz"``; rows advance along the second axis.

    Returns:
        ``(n, 3)`` template in metres, centroid at the origin.
    """
    n = _check_n(n)
    spacing = _check_pos(spacing, "spacing")
    if cols is None:
        cols = math.ceil(math.sqrt(n))
    if isinstance(cols, bool) or not isinstance(cols, (int, np.integer)) or cols < 1:
        raise ValueError(f"cols must be a positive integer, got {cols!r}")
    k = np.arange(n)
    uv = spacing * np.stack([k % cols, k // cols], axis=1).astype(np.float64)
    return _centre(_embed(uv, plane))


# --------------------------------------------------------------------------- 3-D shapes
def tetrahedron(n: int = 4, spacing: float = DEFAULT_SPACING) -> NDArray[np.float64]:
    """Regular tetrahedron (one UAV per vertex, edge ``spacing`` metres). Needs ``n == 4``;
    there is no general-``N`` version (use :func:`sphere` for a 3-D shell of any size)."""
    if _check_n(n) != 4:
        raise ValueError(f"tetrahedron needs exactly n=4 UAVs, got {n}")
    spacing = _check_pos(spacing, "spacing")
    v = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=np.float64)
    return _centre(v * spacing / (2.0 * math.sqrt(2.0)))


def octahedron(n: int = 6, spacing: float = DEFAULT_SPACING) -> NDArray[np.float64]:
    """Regular octahedron (one UAV per vertex, edge ``spacing`` metres). Needs ``n == 6``."""
    if _check_n(n) != 6:
        raise ValueError(f"octahedron needs exactly n=6 UAVs, got {n}")
    spacing = _check_pos(spacing, "spacing")
    v = np.vstack([np.eye(3), -np.eye(3)])
    return _centre(v * spacing / math.sqrt(2.0))


def cube(n: int = 8, spacing: float = DEFAULT_SPACING) -> NDArray[np.float64]:
    """Cubic lattice ``m x m x m`` with pitch ``spacing`` metres. Needs ``n = m^3``
    (1, 8, 27, 64, ...); ``n = 8`` is the cube's vertices."""
    n = _check_n(n)
    spacing = _check_pos(spacing, "spacing")
    m = round(n ** (1.0 / 3.0))
    if m**3 != n:
        raise ValueError(f"cube needs a perfect cube number of UAVs (1, 8, 27, ...), got {n}")
    k = np.arange(n)
    ijk = np.stack([k % m, (k // m) % m, k // (m * m)], axis=1).astype(np.float64)
    return _centre(spacing * ijk)


def sphere(n: int, spacing: float = DEFAULT_SPACING) -> NDArray[np.float64]:
    """``n`` UAVs on a spherical shell (Fibonacci lattice), any ``n >= 1``.

    The radius is chosen so that the closest pair of UAVs is exactly ``spacing`` metres apart.
    """
    n = _check_n(n)
    spacing = _check_pos(spacing, "spacing")
    if n == 1:
        return np.zeros((1, 3))
    i = np.arange(n, dtype=np.float64)
    z = 1.0 - (2.0 * i + 1.0) / n
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    pts = _centre(np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1))
    d = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=-1)
    d[np.diag_indices(n)] = np.inf
    return pts * (spacing / d.min())


# --------------------------------------------------------------------------- block letters
# Glyphs in a box of height 2 (drawing units), width ``w``; strokes are polylines with a kind
# (see _sample_polyline). Later strokes of a glyph exclude the ends they share with earlier
# ones ("inner"/"tail"), so no two UAVs can land on the same junction.
_Stroke = tuple[str, tuple[tuple[float, float], ...]]
_GLYPHS: dict[str, tuple[float, tuple[_Stroke, ...]]] = {
    "A": (1.0, (("open", ((0, 0), (0.5, 2), (1, 0))), ("inner", ((0.25, 1), (0.75, 1))))),
    "B": (1.0, (
        ("closed", ((0, 0), (0, 2), (0.7, 2), (1, 1.7), (1, 1.3), (0.7, 1), (1, 0.7),
                    (1, 0.3), (0.7, 0))),
        ("inner", ((0, 1), (0.7, 1))))),
    "C": (1.0, (("open", ((1, 2), (0, 2), (0, 0), (1, 0))),)),
    "D": (1.0, (("closed", ((0, 0), (0, 2), (0.6, 2), (1, 1.5), (1, 0.5), (0.6, 0))),)),
    "E": (1.0, (("open", ((1, 2), (0, 2), (0, 0), (1, 0))), ("tail", ((0, 1), (0.8, 1))))),
    "F": (1.0, (("open", ((1, 2), (0, 2), (0, 0))), ("tail", ((0, 1), (0.8, 1))))),
    "G": (1.0, (("open", ((1, 2), (0, 2), (0, 0), (1, 0), (1, 1), (0.5, 1))),)),
    "H": (1.0, (("open", ((0, 0), (0, 2))), ("open", ((1, 0), (1, 2))),
                ("inner", ((0, 1), (1, 1))))),
    "I": (0.0, (("open", ((0, 0), (0, 2))),)),
    "J": (1.0, (("open", ((0, 0.6), (0, 0), (1, 0), (1, 2))),)),
    "K": (1.0, (("open", ((0, 0), (0, 2))), ("tail", ((0, 1), (1, 2))),
                ("tail", ((0, 1), (1, 0))))),
    "L": (1.0, (("open", ((0, 2), (0, 0), (1, 0))),)),
    "M": (1.0, (("open", ((0, 0), (0, 2), (0.5, 1), (1, 2), (1, 0))),)),
    "N": (1.0, (("open", ((0, 0), (0, 2), (1, 0), (1, 2))),)),
    "O": (1.0, (("closed", ((0, 0), (0, 2), (1, 2), (1, 0))),)),
    "P": (1.0, (("open", ((0, 0), (0, 2), (1, 2), (1, 1))), ("inner", ((1, 1), (0, 1))))),
    "Q": (1.0, (("closed", ((0, 0), (0, 2), (1, 2), (1, 0))),
                ("tail", ((0.6, 0.5), (1.2, -0.3))))),
    "R": (1.0, (("open", ((0, 0), (0, 2), (1, 2), (1, 1))), ("inner", ((1, 1), (0, 1))),
                ("tail", ((0.4, 1), (1, 0))))),
    "S": (1.0, (("open", ((1, 2), (0, 2), (0, 1), (1, 1), (1, 0), (0, 0))),)),
    "T": (1.0, (("open", ((0, 2), (1, 2))), ("tail", ((0.5, 2), (0.5, 0))))),
    "U": (1.0, (("open", ((0, 2), (0, 0), (1, 0), (1, 2))),)),
    "V": (1.0, (("open", ((0, 2), (0.5, 0), (1, 2))),)),
    "W": (1.0, (("open", ((0, 2), (0.25, 0), (0.5, 1.2), (0.75, 0), (1, 2))),)),
    "X": (1.0, (("open", ((0, 0), (1, 2))), ("tail", ((0.5, 1), (0, 2))),
                ("tail", ((0.5, 1), (1, 0))))),
    "Y": (1.0, (("open", ((0, 2), (0.5, 1), (1, 2))), ("tail", ((0.5, 1), (0.5, 0))))),
    "Z": (1.0, (("open", ((0, 2), (1, 2), (0, 0), (1, 0))),)),
}
_LETTER_GAP = 0.6  # drawing units between glyph boxes
_SPACE_WIDTH = 1.0

#: Characters :func:`word` can draw (case-insensitive), plus the space.
LETTERS: str = "".join(sorted(_GLYPHS))


def word(
    text: str,
    n: int,
    spacing: float = DEFAULT_SPACING,
    height: float | None = None,
    plane: str = "xy",
) -> NDArray[np.float64]:
    """Block letters spelled by ``n`` UAVs, e.g. ``word("ICRA", 12)`` (paper Fig. 1).

    UAVs are spread over the letters' strokes: every letter gets at least one UAV, the rest
    are shared in proportion to stroke length, and within a stroke the ends and corners are
    taken first when there are enough UAVs for them (otherwise UAVs are spaced evenly by arc
    length), the rest evenly along the segments. Supported characters: ``A-Z`` (any case) and
    spaces.

    Args:
        text: the word(s) to draw.
        n: number of UAVs, at least the number of letters.
        spacing: mean arc length between neighbouring UAVs along the strokes, metres; the
            word's size therefore grows with ``n``. Ignored when ``height`` is given.
        height: letter height in metres (overrides ``spacing``).
        plane: ``"xy"`` (default: seen from above, reading along ``+x``, letters pointing to
            ``+y``), ``"xz"`` or ``"yz"`` (upright).

    Returns:
        ``(n, 3)`` template in metres, centroid at the origin.
    """
    if not isinstance(text, str):
        raise ValueError(f"text must be a string, got {text!r}")
    n = _check_n(n)
    letters: list[list[tuple[str, NDArray[np.float64], float]]] = []
    cursor = 0.0
    for ch in text.upper():
        if ch == " ":
            cursor += _SPACE_WIDTH
            continue
        if ch not in _GLYPHS:
            raise ValueError(f"word() cannot draw {ch!r}; supported: {LETTERS} and space")
        width, strokes = _GLYPHS[ch]
        letters.append([
            (kind, np.asarray(pts, dtype=np.float64) + [cursor, 0.0],
             _polyline_length(pts, kind))
            for kind, pts in strokes
        ])
        cursor += width + _LETTER_GAP
    if not letters:
        raise ValueError("text has no letters")
    if n < len(letters):
        raise ValueError(
            f"word {text!r} needs at least {len(letters)} UAVs (one per letter), got {n}"
        )
    letter_len = [sum(s[2] for s in strokes) for strokes in letters]
    per_letter = _allocate(n, letter_len, [1] * len(letters))
    uv = []
    for strokes, m in zip(letters, per_letter):
        per_stroke = _allocate(m, [s[2] for s in strokes], [1] + [0] * (len(strokes) - 1))
        uv.extend(
            _sample_polyline_corners(pts, k, kind)
            for (kind, pts, _), k in zip(strokes, per_stroke)
        )
    uv_arr = np.vstack(uv)
    if height is not None:
        scale = _check_pos(height, "height") / 2.0
    else:
        scale = _check_pos(spacing, "spacing") * n / float(sum(letter_len))
    return _centre(_embed(uv_arr * scale, plane))


# --------------------------------------------------------------------------- custom shapes
def custom(points: ArrayLike, center: bool = True, plane: str = "xy") -> NDArray[np.float64]:
    """Template from a user point list.

    Args:
        points: ``(N, 3)`` offsets in metres, or ``(N, 2)`` drawing coordinates placed in
            ``plane``. Must be finite and pairwise distinct.
        center: subtract the centroid (default) so that the template is centred on the origin.
        plane: plane for ``(N, 2)`` input.

    Returns:
        A new ``(N, 3)`` float64 array.

    Raises:
        ValueError: wrong shape, non-finite values or two coincident points.
    """
    try:
        arr = np.array(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"points must be an (N, 3) array of numbers: {exc}") from None
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] not in (2, 3):
        raise ValueError(f"points must have shape (N, 3) or (N, 2) with N >= 1, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("points must be finite")
    if arr.shape[1] == 2:
        arr = _embed(arr, plane)
    if arr.shape[0] > 1:
        d = np.linalg.norm(arr[:, None, :] - arr[None, :, :], axis=-1)
        d[np.diag_indices(arr.shape[0])] = np.inf
        if d.min() <= 0.0:
            i, j = np.unravel_index(int(np.argmin(d)), d.shape)
            raise ValueError(f"points {i} and {j} coincide")
    return _centre(arr) if center else arr


# --------------------------------------------------------------------------- registry
ShapeFn = Callable[..., NDArray[np.float64]]

_REGISTRY: dict[str, ShapeFn] = {
    "ring": ring,
    "circle": ring,
    "polygon": polygon,
    "square": square,
    "triangle": triangle,
    "hexagon": hexagon,
    "arrow": arrow,
    "line": line,
    "line_horizontal": line_horizontal,
    "hline": line_horizontal,
    "line_vertical": line_vertical,
    "vline": line_vertical,
    "column": lambda n, spacing=DEFAULT_SPACING: line(n, spacing, "x"),
    "grid": grid,
    "tetrahedron": tetrahedron,
    "octahedron": octahedron,
    "cube": cube,
    "sphere": sphere,
    "word": lambda n, text, **kw: word(text, n, **kw),
}


def register_shape(name: str, fn: ShapeFn, overwrite: bool = False) -> None:
    """Add a shape factory ``fn(n, **kw) -> (n, 3)`` under ``name`` for :func:`make_shape`."""
    key = name.lower()
    if key in _REGISTRY and not overwrite:
        raise ValueError(f"shape {name!r} already registered (pass overwrite=True)")
    if ":" in key:
        raise ValueError("shape names may not contain ':'")
    _REGISTRY[key] = fn


def available_shapes() -> list[str]:
    """Names accepted by :func:`make_shape` (besides ``"word:TEXT"``)."""
    return sorted(_REGISTRY)


def make_shape(name: str, n: int, **kw) -> NDArray[np.float64]:
    """Build a template by name: ``make_shape("square", 4, spacing=3.0)``.

    ``name`` is case-insensitive; ``"word:ICRA"`` is short for ``make_shape("word", n,
    text="ICRA")``. Keyword arguments go to the shape function.

    Raises:
        ValueError: unknown name, or an ``n`` the shape cannot take (e.g. a tetrahedron
            with ``n != 4``).
    """
    if not isinstance(name, str):
        raise ValueError(f"shape name must be a string, got {name!r}")
    key = name.strip().lower()
    if key.startswith("word:"):
        return word(name.strip()[5:], n, **kw)
    if key not in _REGISTRY:
        known = ", ".join(available_shapes())
        raise ValueError(f"unknown shape {name!r}; known: {known}, word:TEXT")
    _check_n(n)
    out = np.asarray(_REGISTRY[key](n, **kw), dtype=np.float64)
    if out.shape != (n, 3):
        raise ValueError(f"shape {name!r} returned shape {out.shape}, expected ({n}, 3)")
    return out


# --------------------------------------------------------------------------- schedules
ShapeSpec = Union[str, ArrayLike]


class FormationSchedule:
    """Piecewise-constant schedule of formation templates.

    ``FormationSchedule([(0.0, square(4)), (20.0, arrow(4))])`` flies a square and switches
    to an arrow at ``t = 20 s`` (the paper's Fig. 6). Entry ``k`` is active for
    ``t_start_k <= t < t_start_{k+1}``; times before the first ``t_start`` use the first
    entry, the last entry stays active forever.

    Args:
        entries: ``(t_start, template)`` pairs with strictly increasing finite ``t_start``
            (seconds) and ``(N, 3)`` templates (metres) that all have the same ``N``.

    Raises:
        ValueError: empty schedule, non-increasing or non-finite times, bad templates or
            differing ``N``.
    """

    def __init__(self, entries: Sequence[tuple[float, ArrayLike]]):
        entries = list(entries)
        if not entries:
            raise ValueError("a FormationSchedule needs at least one (t_start, template) entry")
        times: list[float] = []
        templates: list[NDArray[np.float64]] = []
        for item in entries:
            try:
                t, tpl = item
            except (TypeError, ValueError):
                msg = f"entries must be (t_start, template) pairs, got {item!r}"
                raise ValueError(msg) from None
            t = float(t)
            if not math.isfinite(t):
                raise ValueError(f"t_start must be finite, got {t}")
            if times and t <= times[-1]:
                raise ValueError(
                    f"t_start values must be strictly increasing: {t} after {times[-1]}"
                )
            arr = custom(tpl, center=False)
            if templates and arr.shape != templates[0].shape:
                raise ValueError(
                    f"all templates must have the same N: {arr.shape[0]} vs {templates[0].shape[0]}"
                )
            arr.setflags(write=False)
            times.append(t)
            templates.append(arr)
        self._times = times
        self._templates = tuple(templates)
        self._desired: list | None = None

    @classmethod
    def from_names(
        cls, entries: Sequence[tuple[float, ShapeSpec]], n: int, **shape_kwargs
    ) -> "FormationSchedule":
        """Schedule from shape names (or arrays): ``from_names([(0, "square"), (20, "arrow")], 4)``.

        ``shape_kwargs`` (e.g. ``spacing``) go to every :func:`make_shape` call.
        """
        built = [
            (t, make_shape(s, n, **shape_kwargs) if isinstance(s, str) else s) for t, s in entries
        ]
        return cls(built)

    @property
    def times(self) -> NDArray[np.float64]:
        """Start times in seconds, shape ``(K,)``."""
        return np.array(self._times)

    @property
    def switch_times(self) -> NDArray[np.float64]:
        """Times (s) at which the template changes, i.e. every start after the first."""
        return np.array(self._times[1:])

    @property
    def templates(self) -> tuple[NDArray[np.float64], ...]:
        """The ``(N, 3)`` templates (read-only arrays), in schedule order."""
        return self._templates

    @property
    def n_agents(self) -> int:
        """Number of UAVs ``N``."""
        return int(self._templates[0].shape[0])

    def __len__(self) -> int:
        return len(self._times)

    def index_at(self, t: float) -> int:
        """Index of the entry active at time ``t`` (seconds)."""
        t = float(t)
        if math.isnan(t):
            raise ValueError("t must not be NaN")
        return max(bisect_right(self._times, t) - 1, 0)

    def template_at(self, t: float) -> NDArray[np.float64]:
        """The ``(N, 3)`` template (metres, read-only) active at time ``t`` (seconds)."""
        return self._templates[self.index_at(t)]

    __call__ = template_at

    def desired_at(self, t: float):
        """The cached :class:`~gym_uav_formation.formation.laplacian.DesiredLaplacian` of
        the template active at ``t``."""
        if self._desired is None:
            from gym_uav_formation.formation.laplacian import DesiredLaplacian

            self._desired = [DesiredLaplacian.from_template(tp) for tp in self._templates]
        return self._desired[self.index_at(t)]

    def __repr__(self) -> str:
        return f"FormationSchedule(times={self._times}, n_agents={self.n_agents})"
