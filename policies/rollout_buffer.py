"""A rollout buffer that stores some observation keys already preprocessed (smaller).

PPO reads every stored sample ``n_epochs`` times. When the policy's first step on a key is a fixed,
parameter-free reduction (the extractor's conservative voxel pooling: 3 x 50 x 100 -> 3 x 13 x 25 for
the "light" front end), doing it once in :meth:`add` instead of once per epoch and minibatch saves that
work, and the minibatch copies shrink by the same factor. The policy must accept both forms of the key
(raw from the env during rollouts, reduced from the buffer during updates) and give the same output;
:class:`policies.features.GraphFeaturesExtractor` does, and MAPPO's first-epoch ratio check would catch
a mismatch.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.buffers import DictRolloutBuffer

Transform = tuple[Callable[[np.ndarray], np.ndarray], tuple[int, ...]]


class CompactDictRolloutBuffer(DictRolloutBuffer):
    """SB3's ``DictRolloutBuffer`` with ``transforms = {key: (fn, per_sample_shape)}`` applied on ``add``.

    ``fn`` maps an ``(n_envs, *raw_shape)`` array to ``(n_envs, *per_sample_shape)``.
    """

    def __init__(self, buffer_size: int, observation_space: spaces.Dict, action_space: spaces.Space, *,
                 transforms: dict[str, Transform], **kwargs: Any) -> None:
        unknown = set(transforms) - set(observation_space.spaces)
        if unknown:
            raise KeyError(f"transforms for keys not in the observation space: {sorted(unknown)}")
        self.transforms = dict(transforms)
        stored = {k: spaces.Box(-np.inf, np.inf, self.transforms[k][1], np.float32) if k in self.transforms else s
                  for k, s in observation_space.spaces.items()}
        super().__init__(buffer_size, spaces.Dict(stored), action_space, **kwargs)

    def add(self, obs: dict[str, np.ndarray], *args: Any, **kwargs: Any) -> None:  # type: ignore[override]
        obs = {k: (self.transforms[k][0](np.asarray(v)) if k in self.transforms else v) for k, v in obs.items()}
        super().add(obs, *args, **kwargs)
