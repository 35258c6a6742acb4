"""Motion primitives, quintic trajectories and dynamic feasibility (pure, vectorized numpy).

Shapes are per UAV: ``(N,)``, ``(N, 3)``, ``(N, 9)``; units SI; outputs in the world frame.
"""

from gym_uav_formation.planning.feasibility import (
    REST_ACCEL_PEAK,
    TIMINGS,
    check_limits,
    make_feasible_trajectory,
    nominal_duration,
    resolve_limits,
    sampled_peaks,
)
from gym_uav_formation.planning.limits import DynamicLimits, default_params
from gym_uav_formation.planning.planner import plan_primitives
from gym_uav_formation.planning.primitives import (
    ACTION_DIM,
    PrimitiveLibrary,
    RefinementBounds,
    TerminalState,
    heading_rotation,
    primitive_endpoints,
    refine_primitives,
)
from gym_uav_formation.planning.quintic import DERIVATIVE_NAMES, QuinticTrajectory, quintic_coefficients

__all__ = [
    "ACTION_DIM",
    "DERIVATIVE_NAMES",
    "DynamicLimits",
    "PrimitiveLibrary",
    "REST_ACCEL_PEAK",
    "TIMINGS",
    "QuinticTrajectory",
    "RefinementBounds",
    "TerminalState",
    "check_limits",
    "default_params",
    "heading_rotation",
    "make_feasible_trajectory",
    "nominal_duration",
    "plan_primitives",
    "primitive_endpoints",
    "quintic_coefficients",
    "refine_primitives",
    "resolve_limits",
    "sampled_peaks",
]
