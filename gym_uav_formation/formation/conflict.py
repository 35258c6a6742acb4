"""Conflict intensity between target tracking and formation keeping (paper eq. 5).

``kappa_j = (1 - cos(v_j0, grad f_j)) / 2``

where ``v_j0`` is UAV ``j``'s velocity relative to the target (m/s) and ``grad f_j`` the
formation-error gradient at UAV ``j`` (e.g. from
:func:`~gym_uav_formation.formation.laplacian.formation_gradient`). ``kappa`` is 0 when the
two vectors are parallel, 0.5 when orthogonal and 1 when antiparallel. The formula is
implemented literally as printed in the paper (with ``+grad f``, not the descent direction).

Zero vectors
------------
The cosine is undefined when either vector is (numerically) zero: the UAV moves with the
target, or the formation is locally perfect. We return ``zero_value`` there, 0.5 by default:
it is the mean of ``kappa`` over uniformly random directions and its value for orthogonal
vectors, i.e. "no directional information", so such a node neither gains nor loses attention
through the ``beta * kappa`` term of eq. 7 relative to an uninformative one (0 would
instead give it the lowest possible attention, 1 the highest). Pass ``zero_value=0.0`` to read
"nothing to conflict with" as no conflict instead.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["CONFLICT_TOL", "conflict_intensity"]

#: Norm below which a vector counts as zero (same units as the vector).
CONFLICT_TOL: float = 1e-9


def conflict_intensity(
    relative_velocity: ArrayLike,
    gradient: ArrayLike,
    tol: float = CONFLICT_TOL,
    zero_value: float = 0.5,
) -> NDArray[np.float64]:
    """Conflict intensity ``kappa = (1 - cos(v_j0, grad f_j)) / 2`` (eq. 5).

    Args:
        relative_velocity: ``v_j0``, UAV velocity minus target velocity, ``(..., N, 3)`` m/s
            (any shapes that broadcast against ``gradient`` with a common last axis work).
        gradient: formation-error gradient ``grad f_j``, ``(..., N, 3)``.
        tol: a vector whose Euclidean norm is ``<= tol`` counts as zero.
        zero_value: value returned where either vector is zero (default 0.5, see module doc);
            must lie in ``[0, 1]``.

    Returns:
        ``(..., N)`` array in ``[0, 1]``, never NaN for finite inputs.
    """
    if not 0.0 <= zero_value <= 1.0:
        raise ValueError(f"zero_value must be in [0, 1], got {zero_value}")
    v = np.asarray(relative_velocity, dtype=np.float64)
    g = np.asarray(gradient, dtype=np.float64)
    if v.ndim < 1 or g.ndim < 1 or v.shape[-1] != g.shape[-1]:
        raise ValueError(f"vectors must share their last axis, got {v.shape} and {g.shape}")
    # Normalise each vector first: avoids overflow of the product of two large norms.
    nv = np.linalg.norm(v, axis=-1)
    ng = np.linalg.norm(g, axis=-1)
    ok = (nv > tol) & (ng > tol)
    vu = v / np.where(nv > tol, nv, 1.0)[..., None]
    gu = g / np.where(ng > tol, ng, 1.0)[..., None]
    cos = np.clip(np.einsum("...k,...k->...", vu, gu), -1.0, 1.0)
    return np.where(ok, 0.5 * (1.0 - cos), zero_value)
