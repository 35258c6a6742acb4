"""Reference controllers in pure numpy: uniform random actions and "fly straight at the target".

Both follow the controller protocol of :mod:`gym_uav_formation.controllers` (``reset(env_info)``
and ``act(observations) -> actions``) and read only each agent's own observation.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

from gym_uav_formation.planning import PrimitiveLibrary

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
    """Straight at the estimated target: the primitive nearest its direction, arriving with its velocity.

    Uses only the agent's own observation (``p_i0`` and ``v_i0`` in the heading frame) and no
    formation or obstacle information: the naive reference a learned policy must beat.
    """

    def __init__(self, library: Optional[PrimitiveLibrary] = None, max_speed: float = 3.75) -> None:
        self.library = library or PrimitiveLibrary()
        ends = self.library.local_endpoints()
        self.directions = ends / np.linalg.norm(ends, axis=1, keepdims=True)
        self.max_speed = max_speed

    def reset(self, env_info: Optional[dict] = None) -> None:
        pass

    def act(self, observations: dict) -> ActionDict:
        out = {}
        for a, o in observations.items():
            s = o["self"]
            v, p_to_target, v_rel = s[0:3], s[3:6], s[6:9]
            d = float(np.linalg.norm(p_to_target))
            k = int(np.argmax(self.directions @ (p_to_target / max(d, 1e-9))))
            refine = np.zeros(9, np.float32)
            refine[0] = np.clip((d - self.library.radius) / (0.5 * self.library.radius), -1, 1)
            refine[3:6] = np.clip((v - v_rel) / self.max_speed, -1, 1)  # the target's velocity
            out[a] = {"primitive": k, "refine": refine}
        return out
