"""One-call planning: primitive index + 9-number refinement -> dynamically feasible quintic reference."""

from __future__ import annotations

from typing import Any

import numpy as np

from gym_uav_formation.planning.feasibility import make_feasible_trajectory, resolve_limits
from gym_uav_formation.planning.limits import DynamicLimits
from gym_uav_formation.planning.primitives import PrimitiveLibrary, RefinementBounds, refine_primitives
from gym_uav_formation.planning.quintic import QuinticTrajectory
from gym_uav_formation.sim.crazyflie import CrazyflieParams

__all__ = ["plan_primitives"]


def plan_primitives(
    p0: np.ndarray,
    v0: np.ndarray,
    a0: np.ndarray,
    index: np.ndarray | int,
    action: np.ndarray,
    heading: np.ndarray | float | None = None,
    params: CrazyflieParams | DynamicLimits | None = None,
    *,
    library: PrimitiveLibrary | None = None,
    bounds: RefinementBounds | None = None,
    clip: bool = False,
    return_info: bool = False,
    **feasibility_kwargs: Any,
) -> QuinticTrajectory | tuple[QuinticTrajectory, dict[str, Any]]:
    """Refine primitives ``index`` (N,) with actions (N, 9) and build feasible references from (N, 3) states.

    ``pT = p0 + q'``; ``v_T``, ``a_T`` come from the refinement (world frame). The refinement bounds
    default to :meth:`RefinementBounds.from_params` with the same limits as the feasibility check.
    Extra keyword arguments go to :func:`make_feasible_trajectory`; with ``return_info`` the info
    dict also holds the :class:`TerminalState` under ``"terminal"``.
    """
    library = PrimitiveLibrary() if library is None else library
    limits = resolve_limits(params)
    bounds = RefinementBounds.from_params(library=library, limits=limits) if bounds is None else bounds
    term = refine_primitives(index, action, heading, library=library, bounds=bounds, clip=clip)
    p0 = np.asarray(p0, dtype=float)
    out = make_feasible_trajectory(
        p0, v0, a0, p0 + term.offset, term.velocity, term.acceleration, limits,
        return_info=return_info, **feasibility_kwargs,
    )
    if return_info:
        traj, info = out
        info["terminal"] = term
        return traj, info
    return out
