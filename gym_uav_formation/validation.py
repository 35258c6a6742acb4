"""Input checks shared by the modules: each raises ``ValueError`` naming the offending input."""

from __future__ import annotations

from typing import Any

import numpy as np


def finite_float(name: str, value: Any) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if isinstance(value, bool) or not np.isfinite(out):
        raise ValueError(f"{name} must be a finite real number, got {value!r}")
    return out


def positive(name: str, value: Any) -> float:
    out = finite_float(name, value)
    if out <= 0.0:
        raise ValueError(f"{name} must be > 0, got {out}")
    return out


def nonnegative(name: str, value: Any) -> float:
    out = finite_float(name, value)
    if out < 0.0:
        raise ValueError(f"{name} must be >= 0, got {out}")
    return out


def finite_array(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    """A float64 copy of ``value`` with exactly ``shape`` and no NaN or inf."""
    arr = np.array(value, dtype=np.float64)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def vec3(name: str, value: Any) -> np.ndarray:
    return finite_array(name, value, (3,))
