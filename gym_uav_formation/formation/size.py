"""Formation size: the RMS radius of a swarm and the log-ratio size error against a template.

The Laplacian error of :mod:`~gym_uav_formation.formation.laplacian` is scale invariant, so neither it
nor its gradient tells a UAV how large the formation should be. This module prices the size alone:
``z(P) = log(R(P) / R(O))^2`` with ``R`` the RMS distance from the centroid, so that twice and half the
template's size cost the same. It is the integrand of the reward's size term
(:func:`gym_uav_formation.rewards.size_term`) and, weighted, part of the env's observed guidance
gradient (``guidance_size_weight``). Pure, vectorized numpy, ``(..., N, 3)`` positions in metres.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

SIZE_FLOOR = 1e-3  # m: radii are floored here, so a collapsed swarm has a finite error (and a zero gradient)


def rms_radius(points: ArrayLike) -> NDArray[np.float64]:
    """RMS distance of the ``N`` points from their centroid, ``(..., N, 3) -> (...)`` (m)."""
    p = np.asarray(points, dtype=np.float64)
    c = p - p.mean(axis=-2, keepdims=True)
    return np.sqrt(np.einsum("...nd,...nd->...", c, c) / p.shape[-2])


def size_error_and_gradient(positions: ArrayLike, template: ArrayLike,
                            floor: float = SIZE_FLOOR) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``z = log(R(P) / R(O))^2`` (dimensionless) and ``dz/dp_i`` (1/m) for every UAV.

    Args:
        positions: ``(..., N, 3)`` UAV positions (m).
        template: ``(N, 3)`` or ``(..., N, 3)`` desired shape (m); only its RMS radius ``R(O)`` matters.
        floor: both radii are floored at this many metres.

    Returns:
        ``(z, grad)`` of shapes ``(...)`` and ``(..., N, 3)``. With ``R = R(P)`` and centroid ``c``,
        ``dz/dp_i = 2 log(R / R(O)) (p_i - c) / (N R^2)``: radial, summing to zero over the UAVs
        (translation invariance). A template of one point (``R(O)`` below ``floor``) gives
        ``z = 0``; a swarm below ``floor`` gives a zero gradient.
    """
    p = np.asarray(positions, dtype=np.float64)
    r_tpl = rms_radius(template)
    r = rms_radius(p)
    has_size = r_tpl >= floor
    log_ratio = np.where(has_size, np.log(np.maximum(r, floor) / np.maximum(r_tpl, floor)), 0.0)
    coef = np.where(has_size & (r > floor), 2.0 * log_ratio / (p.shape[-2] * np.maximum(r, floor) ** 2), 0.0)
    grad = coef[..., None, None] * (p - p.mean(axis=-2, keepdims=True))
    return log_ratio ** 2, grad


def size_error(positions: ArrayLike, template: ArrayLike, floor: float = SIZE_FLOOR) -> NDArray[np.float64]:
    """``z = log(R(P) / R(O))^2`` alone (see :func:`size_error_and_gradient`), shape ``(...)``."""
    return size_error_and_gradient(positions, template, floor)[0]


def check_guidance_size(weight: float, scale: float) -> tuple[float, float]:
    """The size cue's ``(guidance_size_weight, guidance_size_scale)`` as floats, or ``ValueError``: the weight must
    be a finite number >= 0 and the scale a finite number > 0 (booleans are refused). Shared by the env and the
    policies that record the cue."""
    if isinstance(weight, bool) or not (np.isfinite(weight) and weight >= 0):
        raise ValueError(f"guidance_size_weight must be a finite number >= 0, got {weight!r}")
    if isinstance(scale, bool) or not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"guidance_size_scale must be a finite number > 0, got {scale!r}")
    return float(weight), float(scale)
