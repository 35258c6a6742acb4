"""FormationTracking-v0 on RLlib's new API stack: RLlib's own ``ParallelPettingZooEnv``, fixed in a thin subclass.

``tune.register_env`` name: :data:`gym_uav_formation.ENV_ID` (``register()``; the env config is
the keywords of :class:`gym_uav_formation.envs.FormationTrackingEnv`).

What the subclass :class:`FormationRLlibEnv` fixes in ``ray.rllib.env.wrappers.pettingzoo_env.
ParallelPettingZooEnv`` (ray 2.60), see ``../shared/FACTS.md``:

- ``render()`` called ``par_env.render(self.render_mode)``; PettingZoo's ``render()`` takes no
  argument (``TypeError``).
- ``agents``/``possible_agents`` came from a ``set`` (scrambled order) and were never updated; here
  they follow the PettingZoo env after every reset and step.
- Only the old-stack ``observation_space``/``action_space`` dicts were filled; the new stack reads
  ``observation_spaces``/``action_spaces``, filled here too.
- Time limits: when every agent reports ``truncated``, ray 2.60's ``MultiAgentEpisode.add_env_step``
  counts them all as done and sets the episode, and through it every agent, *terminated*
  ("Case 2: some agents truncated, the others terminated"), so no value is ever bootstrapped at
  the time limit. At the time limit this env reports ``truncateds == {"__all__": True}`` and False
  per agent; RLlib then marks every agent truncated only (a test runs both through
  ``MultiAgentEpisode``).

Underneath, :class:`policies.rllib.inactive.InactiveAgentsWrapper` keeps crashed UAVs in the
episode as inactive agents (RLlib would otherwise mark the whole episode terminated, and not
bootstrap the survivors, when some crashed and the rest hit the time limit), puts the global
``state`` into each observation (the centralized critic's input: an observation entry that only
the value path reads) and flattens the action to ``Box(10)``.
"""

from __future__ import annotations

from typing import Any, Optional

from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

from gym_uav_formation import ENV_ID
from gym_uav_formation.envs import FormationTrackingEnv
from policies.rllib.inactive import InactiveAgentsWrapper

__all__ = ["FormationRLlibEnv", "make_env", "register", "ENV_ID"]


class FormationRLlibEnv(ParallelPettingZooEnv):
    """``ParallelPettingZooEnv`` over ``InactiveAgentsWrapper(env)``; see the module docstring."""

    def __init__(self, env) -> None:
        super().__init__(env)
        self.possible_agents = list(self.par_env.possible_agents)
        self.agents = list(self.par_env.agents) or list(self.possible_agents)
        self._agent_ids = set(self.possible_agents)
        self.observation_spaces = {a: self.par_env.observation_space(a) for a in self.possible_agents}
        self.action_spaces = {a: self.par_env.action_space(a) for a in self.possible_agents}
        self.render_mode = getattr(self.par_env, "render_mode", None)

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        out = super().reset(seed=seed, options=options)
        self.agents = list(self.par_env.agents)
        return out

    def step(self, action_dict: dict):
        obs, rewards, terminateds, truncateds, infos = super().step(action_dict)
        self.agents = list(self.par_env.agents)
        if truncateds["__all__"] and not terminateds["__all__"]:
            truncateds = {**{a: False for a in truncateds}, "__all__": True}  # see the module docstring
        return obs, rewards, terminateds, truncateds, infos

    def render(self) -> Any:
        return self.par_env.render()

    def state(self):
        return self.par_env.state()


def make_env(config: Optional[dict] = None) -> FormationRLlibEnv:
    """The env creator RLlib calls with its ``env_config`` (the env's keywords)."""
    return FormationRLlibEnv(InactiveAgentsWrapper(FormationTrackingEnv(**dict(config or {}))))


def register(name: str = ENV_ID) -> str:
    """Register :func:`make_env` with Tune under ``name`` (the project's env id); returns the name."""
    from ray.tune.registry import register_env

    register_env(name, make_env)
    return name
