"""A PettingZoo-level wrapper that RLlib needs under the env: every UAV stays in the episode to its end.

:class:`InactiveAgentsWrapper` wraps a PettingZoo ``ParallelEnv`` whose agents can leave early
(:class:`gym_uav_formation.envs.FormationTrackingEnv`: a crashed UAV terminates). It needs no Ray.

Why: RLlib's multi-agent episode marks the *whole* episode terminated when some agents terminated
and the others are truncated at the time limit (``../shared/FACTS.md``, "Ray RLlib"), so the
survivors' last values would not be bootstrapped. The SB3 adapter
(:class:`policies.vec_env.PettingZooVecEnv`) keeps a crashed UAV's slot as an absorbing state; this
wrapper does the same in the PettingZoo convention:

- ``agents`` is always every possible agent, in the env's order, until the episode ends.
- A UAV that terminates or is truncated while others fly on is *inactive* from that step: its
  observation is all zeros (``"state"`` included), its reward is the env's reward on that step and
  0 after, its ``terminated``/``truncated`` stay False, and ``info["active"]`` is False. Its actions
  are ignored (the env rejects actions of terminated agents).
- When the env's episode ends, every agent gets the same end: ``truncated`` when the env truncated
  any survivor at the time limit (the inactive ones included, so RLlib bootstraps everyone; their
  zero observation's value tends to 0, as the SB3 absorbing slots' does), ``terminated`` when every
  UAV terminated.
- ``"state"``: each agent's observation carries the env's global ``state()`` (zero for inactive
  agents), for a centralized critic only; the actor must not read it.
- Actions are flat ``Box(10,)`` per agent, ``[primitive_index, refine (9)]``, as the SB3 adapter's:
  the index is rounded and clipped, the refinement clipped. NaN or inf in an active agent's
  action raises ``ValueError`` before anything reaches the env.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv

from policies.flat_actions import FlatHybridActions

STATE_KEY = "state"

__all__ = ["InactiveAgentsWrapper", "STATE_KEY"]


class InactiveAgentsWrapper(ParallelEnv):
    """See the module docstring. ``env``: a PettingZoo ParallelEnv with Dict observations, Dict(primitive, refine)
    actions, a Box ``state_space`` and ``state()``."""

    def __init__(self, env: ParallelEnv) -> None:
        self.env = env
        self.possible_agents = list(env.possible_agents)
        self.agents: list[str] = []
        self.metadata = dict(getattr(env, "metadata", {}))
        self.render_mode = getattr(env, "render_mode", None)
        first = self.possible_agents[0]
        agent_space, act = env.observation_space(first), env.action_space(first)
        if not isinstance(agent_space, spaces.Dict) or STATE_KEY in agent_space.spaces:
            raise TypeError(f"per-agent observations must be a Dict without a {STATE_KEY!r} key, got {agent_space}")
        self.flat = FlatHybridActions(act)  # TypeError for any other action space
        self._obs_space = spaces.Dict({**agent_space.spaces, STATE_KEY: env.state_space})
        self._act_space = self.flat.space
        self.observation_spaces = {a: self._obs_space for a in self.possible_agents}
        self.action_spaces = {a: self._act_space for a in self.possible_agents}
        self._zero = {k: np.clip(np.zeros(sp.shape, sp.dtype), sp.low, sp.high).astype(sp.dtype)
                      for k, sp in self._obs_space.spaces.items()}
        self.active: dict[str, bool] = {}

    def observation_space(self, agent: str) -> spaces.Dict:
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Box:
        return self._act_space

    @property
    def unwrapped(self) -> ParallelEnv:
        return self.env.unwrapped

    def state(self) -> np.ndarray:
        return self.env.state()

    def _obs(self, obs: dict, state: np.ndarray) -> dict:
        out = {k: np.asarray(v, dtype=self._obs_space[k].dtype) for k, v in obs.items()}
        out[STATE_KEY] = np.asarray(state, dtype=self._obs_space[STATE_KEY].dtype)
        return out

    def zero_observation(self) -> dict:
        return {k: v.copy() for k, v in self._zero.items()}

    def reset(self, seed: Optional[int] = None, options: Optional[dict] = None):
        obs, infos = self.env.reset(seed=seed, options=options)
        state = self.env.state()
        self.agents = list(self.possible_agents)
        self.active = {a: a in obs for a in self.agents}
        out = {a: self._obs(obs[a], state) if self.active[a] else self.zero_observation() for a in self.agents}
        return out, {a: {**dict((infos or {}).get(a, {})), "active": self.active[a]} for a in self.agents}

    def decode(self, actions: dict[str, Any]) -> dict[str, dict]:
        """Flat actions of the active agents -> the env's Dict actions (index rounded and clipped, refinement clipped)."""
        out = {}
        for agent in self.agents:
            if not self.active.get(agent, False):
                continue
            if agent not in actions:
                raise ValueError(f"no action for active agent {agent!r}")
            out[agent] = self.flat.decode(actions[agent], agent)
        return out

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("the episode is over: call reset()")
        env_actions = self.decode(actions)
        obs, rewards, terms, truncs, infos = self.env.step(env_actions)
        state = self.env.state()
        over = not self.env.agents
        out_obs, out_rew, out_term, out_trunc, out_info = {}, {}, {}, {}, {}
        for agent in self.agents:
            was = self.active[agent]
            info = dict(infos.get(agent, {})) if was else {}
            out_rew[agent] = float(rewards.get(agent, 0.0)) if was else 0.0
            leaves = was and (terms.get(agent, False) or truncs.get(agent, False) or agent not in self.env.agents)
            if leaves:
                self.active[agent] = False
            out_obs[agent] = self._obs(obs[agent], state) if self.active[agent] and agent in obs else self.zero_observation()
            out_term[agent] = out_trunc[agent] = False
            info["active"] = self.active[agent]
            out_info[agent] = info
        if over:
            # one end for everyone: truncated if any UAV hit the time limit, else (all crashed) terminated
            truncated = any(bool(truncs.get(a, False)) and not bool(terms.get(a, False)) for a in truncs)
            for agent in self.agents:
                out_trunc[agent], out_term[agent] = truncated, not truncated
            self.agents = []
        return out_obs, out_rew, out_term, out_trunc, out_info

    def render(self) -> Any:
        return self.env.render()

    def close(self) -> None:
        self.env.close()
