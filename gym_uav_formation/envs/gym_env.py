"""The same task as one Gymnasium agent: the whole swarm, with a leading agent axis."""

from __future__ import annotations

from typing import Any, Optional

import gymnasium
import numpy as np
from gymnasium import spaces

from gym_uav_formation.envs.formation_tracking import FormationTrackingEnv


class FormationTrackingGymEnv(gymnasium.Env):
    """Gymnasium view of :class:`FormationTrackingEnv` (same keyword arguments).

    - **Observation:** the per-agent ``Dict`` with every entry stacked on a leading agent axis, e.g.
      ``voxels`` (N, 3, 50, 100), ``self`` (N, 36) and ``nodes`` (N, max_agents, 10). Slots of
      terminated UAVs are zeros.
    - **Action:** ``Dict(primitive=MultiDiscrete([15] * N), refine=Box(-1, 1, (N, 9)))``. Actions of
      terminated UAVs are ignored.
    - **Reward:** the team reward, i.e. the mean over the UAVs alive at the start of the step of
      their eq. 8 rewards. ``info["reward_terms"]`` holds the same mean per term, and the terms sum
      to the reward.
    - **Termination:** the episode terminates when any UAV is terminated (a swarm that loses a UAV
      has failed), and truncates as the parallel env does.
    - ``info["agents"]`` holds the per-agent infos.
    """

    metadata = FormationTrackingEnv.metadata

    def __init__(self, **kwargs: Any) -> None:
        self.par = FormationTrackingEnv(**kwargs)
        self.render_mode = self.par.render_mode
        n = self.par.num_uavs
        agent_obs = self.par.observation_space(self.par.possible_agents[0])
        self.observation_space = spaces.Dict({
            k: spaces.Box(np.broadcast_to(sp.low, (n,) + sp.shape).copy(), np.broadcast_to(sp.high, (n,) + sp.shape).copy(),
                          (n,) + sp.shape, sp.dtype)
            for k, sp in agent_obs.spaces.items()})
        self.action_space = spaces.Dict({"primitive": spaces.MultiDiscrete([self.par.library.n_primitives] * n),
                                         "refine": spaces.Box(-1.0, 1.0, (n, 9), np.float32)})

    def _stack(self, obs: dict) -> dict:
        out = {k: np.zeros(sp.shape, sp.dtype) for k, sp in self.observation_space.spaces.items()}
        for agent, o in obs.items():
            i = self.par.agent_index[agent]
            for k, v in o.items():
                out[k][i] = v
        return out

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        obs, infos = self.par.reset(seed=seed, options=options)
        return self._stack(obs), {"agents": infos}

    def step(self, action: dict):
        if not isinstance(action, dict) or set(action) != {"primitive", "refine"}:
            raise ValueError("action must be a dict with keys 'primitive' (N,) and 'refine' (N, 9)")
        prim = np.asarray(action["primitive"])
        refine = np.asarray(action["refine"])
        n = self.par.num_uavs
        if prim.shape != (n,) or refine.shape != (n, 9):
            raise ValueError(f"primitive must have shape ({n},) and refine ({n}, 9); got {prim.shape} and {refine.shape}")
        acts = {a: {"primitive": prim[self.par.agent_index[a]], "refine": refine[self.par.agent_index[a]]} for a in self.par.agents}
        obs, rewards, terms, truncs, infos = self.par.step(acts)
        reward = float(np.mean(list(rewards.values())))
        keys = next(iter(infos.values()))["reward_terms"].keys()
        info = {"agents": infos, "reward_terms": {k: float(np.mean([i["reward_terms"][k] for i in infos.values()])) for k in keys},
                "step_metrics": dict(next(iter(infos.values()))["step_metrics"])}
        episode = next(iter(infos.values())).get("episode")
        terminated = any(terms.values())
        truncated = any(truncs.values()) and not terminated
        if episode is None and (terminated or truncated):
            episode = self.par.episode_metrics()
        if episode is not None:
            info["episode_metrics"] = dict(episode)
        if terminated or truncated:
            self.par._needs_reset = True
        return self._stack(obs), reward, terminated, truncated, info

    def state(self) -> np.ndarray:
        return self.par.state()

    def render(self):
        return self.par.render()

    def close(self) -> None:
        self.par.close()
