"""Throwaway diagnostic (twenty-first session): pb17 with the refinement's terminal speed capped at deployment."""
import os

import numpy as np

from policies.controllers import load_policy

V_MAX_T = 7.5


class SpeedCap:
    name = "speedcap"

    def __init__(self):
        self.inner = load_policy(os.environ["SPEEDCAP_ZIP"])
        self.cap = float(os.environ.get("SPEEDCAP_MS", "2.5")) / V_MAX_T

    def reset(self, env_info=None):
        self.inner.reset(env_info)

    def act(self, observations):
        out = self.inner.act(observations)
        for a, act in out.items():
            u = np.array(act["refine"], dtype=np.float32, copy=True)
            n = float(np.linalg.norm(u[3:6]))
            if n > self.cap:
                u[3:6] *= self.cap / n
            out[a] = {**act, "refine": u}
        return out


def make():
    return SpeedCap()
