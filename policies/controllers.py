"""Controllers with the ``act(observations) -> actions`` protocol: the trained policy and two references.

``act`` maps a PettingZoo observation dict ``{agent: obs}`` to the action dict for every agent in
it, for any number of agents. The trained policy's actor reads only the local observation (the
global ``state`` is for its critic), so a controller needs nothing but what the env returns.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import numpy as np
import torch

from gym_uav_formation.envs.wrappers import decode_flat_actions
from gym_uav_formation.planning import PrimitiveLibrary

ActionDict = dict[str, dict[str, Any]]


def _flat_to_dict(agents: list[str], flat: np.ndarray, n_primitives: int = 15) -> ActionDict:
    prim, refine = decode_flat_actions(flat, n_primitives)
    return {a: {"primitive": int(prim[i]), "refine": refine[i]} for i, a in enumerate(agents)}


class PolicyController:
    """A trained :class:`policies.policy.GraphMAPPOPolicy` behind the ``act`` protocol.

    Deterministic by default (the most likely primitive and its mean refinement).
    """

    def __init__(self, policy, deterministic: bool = True) -> None:
        self.policy = policy.eval()
        self.deterministic = deterministic
        self.keys = [k for k in ("self", "voxels", "nodes", "edges", "mask")]

    def reset(self, env_info: Optional[dict] = None) -> None:
        pass

    @torch.no_grad()
    def act(self, observations: dict[str, dict[str, np.ndarray]]) -> ActionDict:
        agents = list(observations)
        if not agents:
            return {}
        batch = {k: torch.as_tensor(np.stack([observations[a][k] for a in agents]), dtype=torch.float32) for k in self.keys}
        pol = self.policy
        features = pol.features_extractor.actor_features(batch)
        latent = pol.mlp_extractor.policy_net(features)
        dist = pol._get_action_dist_from_latent(latent)
        flat = dist.get_actions(deterministic=self.deterministic).cpu().numpy()
        return _flat_to_dict(agents, flat, pol.action_dist.n_primitives)


def load_policy(path: str | Path, deterministic: bool = True) -> PolicyController:
    """Load any checkpoint saved by :class:`policies.mappo.MAPPO` (``.zip``)."""
    from policies.mappo import MAPPO

    model = MAPPO.load(str(path), device="cpu")
    return PolicyController(model.policy, deterministic=deterministic)


PRETRAINED = Path(__file__).resolve().parent / "pretrained" / "mappo_paper_medium_n6.zip"


def load_pretrained(deterministic: bool = True) -> PolicyController:
    """The checkpoint shipped in ``policies/pretrained/`` (trained on paper-medium, N = 6)."""
    if not PRETRAINED.is_file():
        raise FileNotFoundError(f"no pretrained checkpoint at {PRETRAINED}")
    return load_policy(PRETRAINED, deterministic)


class RandomController:
    """Uniform random primitive and refinement (seeded)."""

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
