"""Formation maths: graph-Laplacian metric, shape templates, formation definitions and
conflict intensity. Pure, vectorized numpy; positions are ``(..., N, 3)`` arrays in metres
(``x`` forward, ``y`` left, ``z`` up)."""

from gym_uav_formation.formation.conflict import CONFLICT_TOL, conflict_intensity
from gym_uav_formation.formation.definitions import (
    DEFINITIONS,
    DisplacementDefinition,
    DistanceDefinition,
    FormationDefinition,
    GraphDefinition,
    PositionDefinition,
    make_definition,
)
from gym_uav_formation.formation.laplacian import (
    DEGREE_EPS,
    DesiredLaplacian,
    adjacency,
    formation_error,
    formation_error_and_gradient,
    formation_error_percent,
    formation_gradient,
    laplacian,
)
from gym_uav_formation.formation.size import SIZE_FLOOR, rms_radius, size_error, size_error_and_gradient
from gym_uav_formation.formation.shapes import (
    DEFAULT_SPACING,
    LETTERS,
    PLANES,
    FormationSchedule,
    arrow,
    available_shapes,
    circle,
    cube,
    custom,
    grid,
    hexagon,
    line,
    line_horizontal,
    line_vertical,
    make_shape,
    octahedron,
    polygon,
    register_shape,
    ring,
    sphere,
    square,
    tetrahedron,
    triangle,
    word,
)

__all__ = [
    # laplacian
    "DEGREE_EPS",
    "DesiredLaplacian",
    "adjacency",
    "laplacian",
    "formation_error",
    "formation_error_percent",
    "formation_gradient",
    "formation_error_and_gradient",
    # size
    "SIZE_FLOOR",
    "rms_radius",
    "size_error",
    "size_error_and_gradient",
    # shapes
    "DEFAULT_SPACING",
    "LETTERS",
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
    "custom",
    "make_shape",
    "register_shape",
    "available_shapes",
    "FormationSchedule",
    # definitions
    "FormationDefinition",
    "PositionDefinition",
    "DisplacementDefinition",
    "DistanceDefinition",
    "GraphDefinition",
    "DEFINITIONS",
    "make_definition",
    # conflict
    "CONFLICT_TOL",
    "conflict_intensity",
]
