"""The flat ``Box(1 + k)`` view of the env's ``Dict(primitive=Discrete, refine=Box(k))`` action.

SB3 and RLlib both want one Box per agent: ``[primitive index, refinement...]``. The SB3 adapter
(:mod:`policies.vec_env`) and the RLlib wrapper (:mod:`policies.rllib.inactive`) share this one
decoder, so both round and clip alike and both refuse NaN before it reaches the physics.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

__all__ = ["FlatHybridActions"]


class FlatHybridActions:
    """Bounds of the flat action and its decoding back into the env's Dict action.

    Attributes:
        space: the flat ``Box(1 + k)``: ``[start, start + n - 1]`` for the index, the refinement's bounds after it.
        prim_lo, prim_hi: the index range; ref_lo, ref_hi: the refinement bounds (float64).
    """

    def __init__(self, act_space: spaces.Space) -> None:
        if not (isinstance(act_space, spaces.Dict) and set(act_space.spaces) == {"primitive", "refine"}
                and isinstance(act_space["primitive"], spaces.Discrete) and isinstance(act_space["refine"], spaces.Box)
                and len(act_space["refine"].shape) == 1):
            raise TypeError(f"per-agent actions must be Dict(primitive=Discrete, refine=Box(k,)), got {act_space}")
        self.prim_lo = int(act_space["primitive"].start)
        self.prim_hi = self.prim_lo + int(act_space["primitive"].n) - 1
        refine = act_space["refine"]
        self.ref_lo, self.ref_hi = refine.low.astype(np.float64), refine.high.astype(np.float64)
        self.space = spaces.Box(np.concatenate([[self.prim_lo], refine.low]).astype(np.float32),
                                np.concatenate([[self.prim_hi], refine.high]).astype(np.float32), dtype=np.float32)

    def decode(self, row, who: str) -> dict:
        """One flat action -> ``{"primitive": int, "refine": float32 (k,)}``: the index rounded and clipped
        into its range, the refinement clipped; ``who`` names the agent in the errors."""
        row = np.asarray(row, dtype=np.float64).reshape(-1)
        if row.shape != self.space.shape:
            raise ValueError(f"action of {who} must have shape {self.space.shape}, got {row.shape}")
        if not np.all(np.isfinite(row)):
            raise ValueError(f"action of {who} contains NaN or inf")
        prim = int(np.clip(np.rint(row[0]), self.prim_lo, self.prim_hi))
        return {"primitive": prim, "refine": np.clip(row[1:], self.ref_lo, self.ref_hi).astype(np.float32)}
