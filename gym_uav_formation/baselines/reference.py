"""Reference controllers in pure numpy: uniform random actions and "fly straight at the target".

Both follow the controller protocol of :mod:`gym_uav_formation.controllers` (``reset(env_info)``
and ``act(observations) -> actions``) and read only each agent's own observation.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

from gym_uav_formation.planning import PrimitiveLibrary, RefinementBounds

ActionDict = dict[str, dict[str, Any]]

__all__ = ["RandomController", "FlyAtTargetController"]


class RandomController:
    """Uniform random primitive and refinement (seeded; ``reset`` restarts the stream)."""

    def __init__(self, seed: int = 0, n_primitives: int = 15) -> None:
        self.seed, self.n_primitives = seed, n_primitives
        self.reset()

    def reset(self, env_info: Optional[dict] = None) -> None:
        self.rng = np.random.default_rng(self.seed)

    def act(self, observations: dict) -> ActionDict:
        return {a: {"primitive": int(self.rng.integers(self.n_primitives)),
                    "refine": self.rng.uniform(-1, 1, 9).astype(np.float32)} for a in observations}


class FlyAtTargetController:
    """Straight at the estimated target, leading it: the naive reference a learned policy must beat.

    Uses only the agent's own observation (``p_i0`` and ``v_i0`` in the heading frame) and no
    formation or obstacle information. Each decision it asks for a terminal velocity of the
    target's velocity plus ``gain`` times the offset to the target (at most ``max_speed``, default the
    refinement's bound) and a segment that ends where the target will be when the segment ends
    (the env's mean-speed timing rule ``T = 2 D / (|v0| + |v_T|)``, solved for ``D`` by a few
    fixed-point steps), on the primitive nearest that direction with its angles refined onto it.

    Args:
        library: the env's primitive library (default ``PrimitiveLibrary()``).
        bounds: refinement bounds (default :meth:`RefinementBounds.from_params` of the library).
        gain: closing gain on the offset to the target [1/s].
        max_speed: terminal speed bound [m/s]; default ``bounds.max_speed``.
        lead_iterations: fixed-point steps of the lead distance.
    """

    def __init__(self, library: Optional[PrimitiveLibrary] = None, bounds: Optional[RefinementBounds] = None,
                 gain: float = 0.5, max_speed: Optional[float] = None, lead_iterations: int = 3) -> None:
        self.gain, self._max_speed = float(gain), max_speed
        self.lead_iterations = int(lead_iterations)
        self._use(library or PrimitiveLibrary(), bounds)

    def _use(self, library: PrimitiveLibrary, bounds: Optional[RefinementBounds]) -> None:
        self.library = library
        self.bounds = bounds or RefinementBounds.from_params(library=self.library)
        elev, azim = self.library.angles(np.arange(self.library.n_primitives))
        self._elev, self._azim = elev, azim
        ends = self.library.local_endpoints()
        self.directions = ends / np.linalg.norm(ends, axis=1, keepdims=True)
        limit = self.bounds.max_speed
        self.max_speed = limit if self._max_speed is None else min(float(self._max_speed), limit)

    def reset(self, env_info: Optional[dict] = None) -> None:
        """Adopts the env's action semantics (library and refinement ranges) when ``env_info`` has the env."""
        env = (env_info or {}).get("env")
        if env is not None and hasattr(env, "refinement_bounds"):
            self._use(env.library, env.refinement_bounds)

    def act(self, observations: dict) -> ActionDict:
        agents = list(observations)
        if not agents:
            return {}
        b, radius = self.bounds, self.library.radius
        d_lo, d_hi = radius - b.delta_d, radius + b.delta_d
        s = np.stack([observations[a]["self"][:9] for a in agents]).astype(float)  # (N, 9), all UAVs at once
        v, p_to_target, v_rel = s[:, 0:3], s[:, 3:6], s[:, 6:9]
        v_target = v - v_rel
        v_end = v_target + self.gain * p_to_target
        v_end *= np.minimum(1.0, self.max_speed / np.maximum(np.linalg.norm(v_end, axis=1), 1e-9))[:, None]
        speed = np.maximum(np.linalg.norm(v, axis=1) + np.linalg.norm(v_end, axis=1), 1e-9)
        aim = p_to_target
        for _ in range(self.lead_iterations):  # where the target is when the segment ends
            dist = np.clip(np.linalg.norm(aim, axis=1), d_lo, d_hi)
            aim = p_to_target + v_target * (2.0 * dist / speed)[:, None]
        reach = np.linalg.norm(aim, axis=1)
        dist = np.clip(reach, d_lo, d_hi)
        unit = aim / np.maximum(reach, 1e-9)[:, None]
        k = np.argmax(unit @ self.directions.T, axis=1)
        az, el = np.arctan2(unit[:, 1], unit[:, 0]), np.arctan2(unit[:, 2], np.linalg.norm(unit[:, :2], axis=1))
        refine = np.zeros((len(agents), 9), np.float32)
        refine[:, 0] = np.clip((dist - radius) / max(b.delta_d, 1e-9), -1, 1)
        refine[:, 1] = np.clip((el - self._elev[k]) / max(b.delta_theta, 1e-9), -1, 1)
        refine[:, 2] = np.clip((az - self._azim[k]) / max(b.delta_phi, 1e-9), -1, 1)
        refine[:, 3:6] = v_end / max(b.max_speed, 1e-9)
        return {a: {"primitive": int(k[i]), "refine": refine[i]} for i, a in enumerate(agents)}
