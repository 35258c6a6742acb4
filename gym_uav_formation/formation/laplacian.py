"""Graph-Laplacian formation metric (paper eq. 1-2, after Quan et al., ICRA 2022).

For a swarm with positions ``p_i`` (metres) the weighted graph is

* adjacency ``A_ij = ||p_i - p_j||^2`` (so ``A_ii = 0``), in m^2,
* degree ``D_i = sum_j A_ij``, in m^2,
* symmetric normalized Laplacian ``L = I - D^-1/2 A D^-1/2`` (dimensionless),

and the formation error against a desired Laplacian ``L_des`` is

``f = ||L - L_des||_F^2`` (dimensionless).

Because ``D^-1/2 A D^-1/2`` is unchanged when every distance is multiplied by the same
factor, ``f`` is invariant to translation, rotation (and reflection) and uniform scaling of
the swarm. It is also invariant to a simultaneous relabelling of swarm and template, but not
to relabelling only one of them: UAV ``i`` is matched with template slot ``i``.

Regularization (coincident UAVs)
--------------------------------
``D_i = 0`` happens only when every UAV sits exactly on ``p_i`` (a collapsed swarm), where
``f`` has no limit (it depends on the direction of approach). We define
``D_i^-1/2 := 0`` whenever ``D_i <= eps`` (default :data:`DEGREE_EPS` = 1e-12 m^2, i.e. a
swarm spread of about a micrometre), and treat such a ``D_i^-1/2`` as a constant when
differentiating. A collapsed swarm thus has ``L = I`` (the edgeless graph), a finite error
``f = ||I - L_des||_F^2 = ||L_des||_F^2 - N`` (20 % in :func:`formation_error_percent`
for a 6-UAV ring template) and a zero gradient. Unlike adding an
epsilon to every degree, this keeps ``f`` exactly scale invariant for every swarm larger than
the threshold.

Gradient
--------
With ``s_i = D_i^-1/2``, ``M = S A S`` and ``G = dF/dM = -2 (L - L_des)`` (symmetrized),
the chain rule through ``M_ij = s_i A_ij s_j`` and ``ds_i = -s_i^3 dD_i / 2`` gives

``dF = sum_ik W_ik dA_ik`` with ``W_ik = G_ik s_i s_k - (c_i + c_k) / 2``,
``c_i = s_i^2 sum_j G_ij M_ij``,

and with ``dA_ik = 2 (p_i - p_k) . (dp_i - dp_k)``

``grad_{p_m} f = 4 sum_k W_mk (p_m - p_k) = 4 (rowsum(W)_m p_m - (W P)_m)``.

Everything is evaluated for all UAVs (and all batch entries) at once with array operations.
"""

from __future__ import annotations

from typing import Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "DEGREE_EPS",
    "DesiredLaplacian",
    "adjacency",
    "laplacian",
    "formation_error",
    "formation_error_percent",
    "formation_gradient",
    "formation_error_and_gradient",
]

#: Degrees (m^2) at or below this value are treated as zero: ``D^-1/2 := 0`` there.
DEGREE_EPS: float = 1e-12


def _as_positions(positions: ArrayLike, name: str = "positions") -> NDArray[np.float64]:
    arr = np.asarray(positions, dtype=np.float64)
    if arr.ndim < 2 or arr.shape[-2] < 1 or arr.shape[-1] < 1:
        raise ValueError(f"{name} must have shape (..., N, 3) with N >= 1, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def adjacency(positions: ArrayLike) -> NDArray[np.float64]:
    """Squared-distance adjacency ``A_ij = ||p_i - p_j||^2``.

    Args:
        positions: UAV positions in metres, shape ``(..., N, 3)`` (any trailing dimension works).

    Returns:
        ``(..., N, N)`` symmetric matrix in m^2 with an exactly zero diagonal.
    """
    p = _as_positions(positions)
    diff = p[..., :, None, :] - p[..., None, :, :]
    return np.einsum("...ijk,...ijk->...ij", diff, diff)


def _normalized(p: NDArray[np.float64], eps: float):
    """Return ``A``, ``s = D^-1/2`` (regularized) and ``M = S A S``."""
    a = adjacency(p)
    d = a.sum(axis=-1)
    ok = d > eps
    s = np.where(ok, 1.0 / np.sqrt(np.where(ok, d, 1.0)), 0.0)
    m = s[..., :, None] * a * s[..., None, :]
    return a, s, m


def laplacian(positions: ArrayLike, eps: float = DEGREE_EPS) -> NDArray[np.float64]:
    """Symmetric normalized Laplacian ``L = I - D^-1/2 A D^-1/2`` (eq. 1).

    Args:
        positions: UAV positions in metres, shape ``(..., N, 3)``.
        eps: degree threshold in m^2; ``D_i <= eps`` gives ``D_i^-1/2 = 0`` (see module doc).

    Returns:
        ``(..., N, N)`` dimensionless symmetric matrix with unit diagonal and off-diagonal
        entries in ``[-1, 0]``.
    """
    p = _as_positions(positions)
    _, _, m = _normalized(p, eps)
    n = p.shape[-2]
    return np.eye(n) - m


class DesiredLaplacian:
    """A precomputed desired Laplacian ``L_des`` (and its squared Frobenius norm).

    Build it once per template with :meth:`from_template` (or wrap an existing matrix with
    :meth:`from_laplacian`) and pass it as ``desired`` to the functions of this module to
    avoid recomputing ``L_des`` every step.

    Attributes:
        laplacian: ``(..., N, N)`` desired Laplacian (read-only array).
        norm_sq: ``(...)`` value of ``||L_des||_F^2`` (at least ``N`` for a template-built one).
    """

    __slots__ = ("laplacian", "norm_sq")

    def __init__(self, laplacian_matrix: ArrayLike):
        mat = np.array(laplacian_matrix, dtype=np.float64)
        if mat.ndim < 2 or mat.shape[-1] != mat.shape[-2] or mat.shape[-1] < 1:
            raise ValueError(f"a Laplacian must have shape (..., N, N), got {mat.shape}")
        if not np.all(np.isfinite(mat)):
            raise ValueError("the desired Laplacian must be finite")
        mat.setflags(write=False)
        self.laplacian = mat
        self.norm_sq = np.einsum("...ij,...ij->...", mat, mat)

    @classmethod
    def from_template(cls, template: ArrayLike, eps: float = DEGREE_EPS) -> "DesiredLaplacian":
        """Laplacian of a template, shape ``(..., N, 3)`` in metres."""
        return cls(laplacian(_as_positions(template, "template"), eps))

    @classmethod
    def from_laplacian(cls, laplacian_matrix: ArrayLike) -> "DesiredLaplacian":
        """Wrap an already computed ``(..., N, N)`` Laplacian."""
        return cls(laplacian_matrix)

    @property
    def n_agents(self) -> int:
        """Number of UAVs ``N``."""
        return int(self.laplacian.shape[-1])

    def __repr__(self) -> str:
        return f"DesiredLaplacian(shape={self.laplacian.shape})"


DesiredLike = Union[ArrayLike, DesiredLaplacian]


def _as_desired(desired: DesiredLike, eps: float) -> DesiredLaplacian:
    if isinstance(desired, DesiredLaplacian):
        return desired
    arr = np.asarray(desired, dtype=np.float64)
    if arr.ndim >= 2 and arr.shape[-1] == 3:
        return DesiredLaplacian.from_template(arr, eps)
    raise ValueError(
        "desired must be an (..., N, 3) template or a DesiredLaplacian; wrap a precomputed "
        f"(N, N) Laplacian with DesiredLaplacian.from_laplacian(L) (got shape {arr.shape})"
    )


def _check_n(p: NDArray[np.float64], des: DesiredLaplacian) -> None:
    if p.shape[-2] != des.n_agents:
        raise ValueError(
            f"positions have N={p.shape[-2]} UAVs but the desired formation has N={des.n_agents}"
        )


def formation_error(
    positions: ArrayLike, desired: DesiredLike, eps: float = DEGREE_EPS
) -> NDArray[np.float64]:
    """Formation error ``f = ||L(positions) - L_des||_F^2`` (eq. 2).

    Args:
        positions: UAV positions in metres, shape ``(..., N, 3)``.
        desired: desired formation, either an ``(N, 3)`` (or broadcastable ``(..., N, 3)``)
            offset template in metres, or a :class:`DesiredLaplacian`.
        eps: degree regularization threshold in m^2 (see module doc).

    Returns:
        Dimensionless error of shape ``(...)`` (a 0-d array for a single swarm), ``>= 0``.
    """
    p = _as_positions(positions)
    des = _as_desired(desired, eps)
    _check_n(p, des)
    e = laplacian(p, eps) - des.laplacian
    return np.einsum("...ij,...ij->...", e, e)


def formation_error_percent(
    positions: ArrayLike, desired: DesiredLike, eps: float = DEGREE_EPS
) -> NDArray[np.float64]:
    """Formation error as a percentage: ``100 * f / ||L_des||_F^2``.

    This package's reading of the paper's "For. Err. (%)" columns (the paper does not state
    its normalization): the error relative to the size of the desired Laplacian.
    ``||L_des||_F^2 = N + sum_{i != j} L_des_ij^2 >= N`` is never zero, so the percentage is
    always defined. It is 0 at the desired shape and at most 400 % for a template-built
    ``L_des`` (``||I - L||_F <= sqrt(N)``). Because the unit diagonal is in the denominator,
    values shrink as ``N`` grows: for a ring template a collapsed swarm (``L = I``) scores
    ``100 * (1 - N / ||L_des||_F^2)``, i.e. 27 % at N = 4, 20 % at N = 6 and 4.5 % at
    N = 32, while 10 cm of position noise on a 2 m-spaced 6-UAV ring gives about 0.04 %.

    Args:
        positions: UAV positions in metres, shape ``(..., N, 3)``.
        desired: ``(N, 3)`` template in metres or a :class:`DesiredLaplacian`.
        eps: degree regularization threshold in m^2.

    Returns:
        Percentage of shape ``(...)``, ``>= 0``.
    """
    des = _as_desired(desired, eps)
    return 100.0 * formation_error(positions, des, eps) / des.norm_sq


def formation_error_and_gradient(
    positions: ArrayLike, desired: DesiredLike, eps: float = DEGREE_EPS
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Error ``f`` and its analytic gradient with respect to every UAV position.

    Args:
        positions: UAV positions in metres, shape ``(..., N, 3)``.
        desired: ``(N, 3)`` template in metres or a :class:`DesiredLaplacian`.
        eps: degree regularization threshold in m^2.

    Returns:
        ``(f, grad)``: ``f`` of shape ``(...)`` (dimensionless) and ``grad = df/dp`` of shape
        ``(..., N, 3)`` in 1/m. The gradient sums to zero over UAVs (translation invariance)
        and is orthogonal to ``p`` (scale invariance) and to rotations.
    """
    p = _as_positions(positions)
    des = _as_desired(desired, eps)
    _check_n(p, des)
    n = p.shape[-2]
    _, s, m = _normalized(p, eps)
    e = (np.eye(n) - m) - des.laplacian
    f = np.einsum("...ij,...ij->...", e, e)
    g = -(e + np.swapaxes(e, -1, -2))  # symmetrized dF/dM
    c = s * s * np.einsum("...ij,...ij->...i", g, m)
    w = g * s[..., :, None] * s[..., None, :] - 0.5 * (c[..., :, None] + c[..., None, :])
    grad = 4.0 * (w.sum(axis=-1)[..., None] * p - w @ p)
    return f, grad


def formation_gradient(
    positions: ArrayLike, desired: DesiredLike, eps: float = DEGREE_EPS
) -> NDArray[np.float64]:
    """Analytic gradient ``df/dp_i`` of :func:`formation_error` for every UAV at once.

    Closed form (see module doc); no autodiff or finite differences.

    Args:
        positions: UAV positions in metres, shape ``(..., N, 3)``.
        desired: ``(N, 3)`` template in metres or a :class:`DesiredLaplacian`.
        eps: degree regularization threshold in m^2.

    Returns:
        ``(..., N, 3)`` gradient in 1/m; all zeros for a collapsed swarm.
    """
    return formation_error_and_gradient(positions, desired, eps)[1]
