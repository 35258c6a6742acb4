"""Throwaway diagnostic (twenty-first session): pb17 whose refinement brakes where its mask has no clear primitive.

Where the recorded mask's clearances are all <= 0 (only the fallback is left), the refinement becomes the
shortest stopping segment along the chosen (fallback) primitive: distance offset -1 (0.5 m), no angle offsets,
terminal velocity and acceleration 0. Elsewhere the network's action is flown unchanged.
"""
import os

import numpy as np

from gym_uav_formation.action_mask import primitive_clearances
from policies.controllers import load_policy


class EmptyBrake:
    name = "emptybrake"

    def __init__(self):
        self.inner = load_policy(os.environ["BRAKE_ZIP"])
        self.kwargs = {}

    def reset(self, env_info=None):
        self.inner.reset(env_info)
        env = (env_info or {}).get("env")
        self.kwargs = {**dict(getattr(env, "mask_kwargs", {})), "config": self.inner.mask_config}

    def act(self, observations):
        out = self.inner.act(observations)
        agents = list(observations)
        clear = primitive_clearances(np.stack([observations[a]["self"][:3] for a in agents]),
                                     np.stack([observations[a]["voxels"] for a in agents]),
                                     np.stack([observations[a]["nodes"] for a in agents]),
                                     np.stack([observations[a]["mask"] for a in agents]), **self.kwargs)
        for j, a in enumerate(agents):
            if (clear[j] > 0).any():
                continue
            u = np.zeros(9, dtype=np.float32)
            u[0] = -1.0
            out[a] = {**out[a], "refine": u}
        return out


def make():
    return EmptyBrake()
