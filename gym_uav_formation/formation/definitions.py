"""The four formation definitions compared in the paper's Fig. 6-7 study.

Each definition holds an ``(N, 3)`` offset template ``o`` (metres) and exposes the same
interface, vectorized over leading batch dimensions:

* ``error(positions, target=None) -> (...)``
* ``gradient(positions, target=None) -> (..., N, 3)`` (analytic)
* ``error_and_gradient(positions, target=None)``

``positions`` are ``(..., N, 3)`` in metres; ``target`` is the ``(..., 3)`` target position in
metres (only the position definition uses it; the others accept and ignore it so they can
be swapped freely). Pair sums run over unordered pairs ``i < j``.

* ``position``: ``sum_i ||p_i - (target + o_i)||^2`` in m^2; invariant to nothing (the
  swarm is pinned to the target).
* ``displacement``: ``sum_{i<j} ||(p_j - p_i) - (o_j - o_i)||^2`` in m^2; invariant to
  translation.
* ``distance``: ``sum_{i<j} (||p_j - p_i||^2 - ||o_j - o_i||^2)^2`` in m^4; invariant to
  translation, rotation and reflection.
* ``graph``: ``||L(p) - L(o)||_F^2`` (:mod:`.laplacian`), dimensionless; invariant to
  translation, rotation, reflection and uniform scaling.

The distance definition uses *squared* distances (the classic distance-based formation
potential): it is a polynomial, so it and its gradient are smooth everywhere, including at
coincident UAVs, where a version with plain norms is not differentiable.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Optional

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gym_uav_formation.formation.laplacian import (
    DEGREE_EPS,
    DesiredLaplacian,
    formation_error_and_gradient,
)

__all__ = [
    "FormationDefinition",
    "PositionDefinition",
    "DisplacementDefinition",
    "DistanceDefinition",
    "GraphDefinition",
    "DEFINITIONS",
    "make_definition",
]


def _template(template: ArrayLike) -> NDArray[np.float64]:
    arr = np.array(template, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] != 3:
        raise ValueError(f"template must have shape (N, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("template must be finite")
    arr.setflags(write=False)
    return arr


class FormationDefinition(ABC):
    """Common interface: a formation error over ``(..., N, 3)`` positions and its gradient.

    Args:
        template: ``(N, 3)`` desired offsets in metres (e.g. from
            :mod:`gym_uav_formation.formation.shapes`).
    """

    #: Registry name of the definition.
    name: str = ""

    def __init__(self, template: ArrayLike):
        self.template = _template(template)

    @property
    def n_agents(self) -> int:
        """Number of UAVs ``N``."""
        return int(self.template.shape[0])

    def _positions(self, positions: ArrayLike) -> NDArray[np.float64]:
        p = np.asarray(positions, dtype=np.float64)
        if p.ndim < 2 or p.shape[-2:] != self.template.shape:
            raise ValueError(
                f"positions must have shape (..., {self.n_agents}, 3), got {p.shape}"
            )
        return p

    @abstractmethod
    def error_and_gradient(
        self, positions: ArrayLike, target: Optional[ArrayLike] = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Error ``(...)`` and gradient ``(..., N, 3)`` with respect to every position."""

    def error(
        self, positions: ArrayLike, target: Optional[ArrayLike] = None
    ) -> NDArray[np.float64]:
        """Formation error, shape ``(...)`` (units in the module table), ``>= 0``."""
        return self.error_and_gradient(positions, target)[0]

    def gradient(
        self, positions: ArrayLike, target: Optional[ArrayLike] = None
    ) -> NDArray[np.float64]:
        """Analytic gradient of :meth:`error`, shape ``(..., N, 3)``."""
        return self.error_and_gradient(positions, target)[1]

    def with_template(self, template: ArrayLike) -> "FormationDefinition":
        """A definition of the same kind for another template (e.g. after a schedule switch)."""
        return type(self)(template)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n_agents={self.n_agents})"


class PositionDefinition(FormationDefinition):
    """Absolute offsets around the target: ``sum_i ||p_i - (target + o_i)||^2`` (m^2).

    ``target`` is ``(..., 3)`` metres; ``None`` means the origin. Gradient
    ``2 (p_i - target - o_i)``. No invariance: the swarm is pinned to the target.
    """

    name = "position"

    def error_and_gradient(self, positions, target=None):
        p = self._positions(positions)
        if target is None:
            r = p - self.template
        else:
            t = np.asarray(target, dtype=np.float64)
            if t.shape[-1:] != (3,):
                raise ValueError(f"target must have shape (..., 3), got {t.shape}")
            r = p - (t[..., None, :] + self.template)
        return np.einsum("...ij,...ij->...", r, r), 2.0 * r


class DisplacementDefinition(FormationDefinition):
    """Relative vectors: ``sum_{i<j} ||(p_j - p_i) - (o_j - o_i)||^2`` (m^2).

    With ``e_i = p_i - o_i`` this equals ``N sum_i ||e_i - mean(e)||^2``, so it is computed in
    O(N); gradient ``2 N (e_i - mean(e))``. Invariant to translation only. ``target`` is
    ignored.
    """

    name = "displacement"

    def error_and_gradient(self, positions, target=None):
        p = self._positions(positions)
        e = p - self.template
        ec = e - e.mean(axis=-2, keepdims=True)
        n = self.n_agents
        return n * np.einsum("...ij,...ij->...", ec, ec), 2.0 * n * ec


class DistanceDefinition(FormationDefinition):
    """Inter-UAV distances: ``sum_{i<j} (||p_j - p_i||^2 - ||o_j - o_i||^2)^2`` (m^4).

    Gradient ``4 sum_j (||p_i - p_j||^2 - ||o_i - o_j||^2) (p_i - p_j)``. Invariant to
    translation, rotation and reflection (not to scale). ``target`` is ignored.
    """

    name = "distance"

    def __init__(self, template: ArrayLike):
        super().__init__(template)
        d = self.template[:, None, :] - self.template[None, :, :]
        self._d2_des = np.einsum("ijk,ijk->ij", d, d)

    def error_and_gradient(self, positions, target=None):
        p = self._positions(positions)
        diff = p[..., :, None, :] - p[..., None, :, :]
        r = np.einsum("...ijk,...ijk->...ij", diff, diff) - self._d2_des
        err = 0.5 * np.einsum("...ij,...ij->...", r, r)  # each unordered pair once
        grad = 4.0 * np.einsum("...ij,...ijk->...ik", r, diff)
        return err, grad


class GraphDefinition(FormationDefinition):
    """Graph-Laplacian definition: ``||L(p) - L(o)||_F^2`` (dimensionless).

    See :mod:`gym_uav_formation.formation.laplacian`. Invariant to translation, rotation and
    uniform scaling. ``target`` is ignored.
    """

    name = "graph"

    def __init__(self, template: ArrayLike, eps: float = DEGREE_EPS):
        super().__init__(template)
        self.eps = float(eps)
        self.desired = DesiredLaplacian.from_template(self.template, self.eps)

    def error_and_gradient(self, positions, target=None):
        return formation_error_and_gradient(self._positions(positions), self.desired, self.eps)

    def with_template(self, template: ArrayLike) -> "GraphDefinition":
        return GraphDefinition(template, self.eps)


#: Registry of definition names (``"laplacian"`` is an alias of ``"graph"``).
DEFINITIONS: dict[str, type[FormationDefinition]] = {
    "position": PositionDefinition,
    "displacement": DisplacementDefinition,
    "distance": DistanceDefinition,
    "graph": GraphDefinition,
    "laplacian": GraphDefinition,
}


def make_definition(name: str, template: ArrayLike, **kw) -> FormationDefinition:
    """Build a definition by name: ``"position"``, ``"displacement"``, ``"distance"`` or
    ``"graph"`` (alias ``"laplacian"``), case-insensitive.

    Raises:
        ValueError: unknown name or a template that is not a finite ``(N, 3)`` array.
    """
    key = str(name).strip().lower()
    if key not in DEFINITIONS:
        raise ValueError(f"unknown formation definition {name!r}; known: {sorted(DEFINITIONS)}")
    return DEFINITIONS[key](template, **kw)
