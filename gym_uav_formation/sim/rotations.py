"""Batched rotation helpers. Quaternions are PyBullet's (x, y, z, w); matrices map body to world."""

from __future__ import annotations

import numpy as np


def quat_to_rotmat(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions (x, y, z, w) -> (..., 3, 3) rotation matrices."""
    q = np.asarray(q, dtype=np.float64)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (yy + zz)
    R[..., 0, 1] = 2 * (xy - wz)
    R[..., 0, 2] = 2 * (xz + wy)
    R[..., 1, 0] = 2 * (xy + wz)
    R[..., 1, 1] = 1 - 2 * (xx + zz)
    R[..., 1, 2] = 2 * (yz - wx)
    R[..., 2, 0] = 2 * (xz - wy)
    R[..., 2, 1] = 2 * (yz + wx)
    R[..., 2, 2] = 1 - 2 * (xx + yy)
    return R


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis; several times faster than ``np.cross`` on small arrays."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def rotmat_to_quat(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) quaternions (x, y, z, w) with w >= 0."""
    R = np.asarray(R, dtype=np.float64)
    shape = R.shape[:-2]
    R = R.reshape(-1, 3, 3)
    w = 0.5 * np.sqrt(np.maximum(0.0, 1.0 + R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2]))
    q = np.empty((R.shape[0], 4))
    ok = w > 0.25  # the fast path divides by w: fine unless the rotation is near 180 degrees
    Ro, wo = R[ok], w[ok]
    q[ok, 0] = (Ro[:, 2, 1] - Ro[:, 1, 2]) / (4 * wo)
    q[ok, 1] = (Ro[:, 0, 2] - Ro[:, 2, 0]) / (4 * wo)
    q[ok, 2] = (Ro[:, 1, 0] - Ro[:, 0, 1]) / (4 * wo)
    q[ok, 3] = wo
    for k in np.flatnonzero(~ok):  # rare: Shepperd's method on the largest diagonal element
        q[k] = _shepperd(R[k])
    return (q / np.linalg.norm(q, axis=-1, keepdims=True)).reshape(shape + (4,))


def _shepperd(R: np.ndarray) -> np.ndarray:
    i = int(np.argmax(np.diag(R)))
    j, k = (i + 1) % 3, (i + 2) % 3
    r = np.sqrt(max(0.0, 1.0 + R[i, i] - R[j, j] - R[k, k]))
    q = np.empty(4)
    q[i] = 0.5 * r
    q[j] = (R[j, i] + R[i, j]) / (2 * r)
    q[k] = (R[k, i] + R[i, k]) / (2 * r)
    q[3] = (R[k, j] - R[j, k]) / (2 * r)
    return -q if q[3] < 0 else q


def yaw_of(R: np.ndarray) -> np.ndarray:
    """Heading angle (rad) of the body x axis projected on the world x-y plane."""
    return np.arctan2(R[..., 1, 0], R[..., 0, 0])


def vee(M: np.ndarray) -> np.ndarray:
    """(..., 3, 3) skew-symmetric matrix -> (..., 3) vector."""
    return np.stack([M[..., 2, 1], M[..., 0, 2], M[..., 1, 0]], -1)


def rotation_from_thrust_yaw(thrust_dir: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Rotation whose body z is ``thrust_dir`` (..., 3) and whose heading is ``yaw`` (...,).

    Standard construction of Lee et al. (2010); well defined while the thrust direction is
    not horizontal, which the controller's tilt limit guarantees.
    """
    b3 = thrust_dir / np.sqrt(np.sum(thrust_dir * thrust_dir, axis=-1, keepdims=True))
    b1c = np.zeros(b3.shape)
    b1c[..., 0], b1c[..., 1] = np.cos(yaw), np.sin(yaw)
    b2 = cross(b3, b1c)
    b2 /= np.sqrt(np.sum(b2 * b2, axis=-1, keepdims=True))
    R = np.empty(b3.shape + (3,))
    R[..., 0], R[..., 1], R[..., 2] = cross(b2, b3), b2, b3
    return R
