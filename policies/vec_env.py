"""PettingZoo ParallelEnv -> stable-baselines3 ``VecEnv`` adapter (one shared policy, one slot per agent).

:class:`PettingZooVecEnv` turns ``n_copies`` copies of a PettingZoo ``ParallelEnv`` with ``N`` agents
each (e.g. :class:`gym_uav_formation.envs.FormationTrackingEnv`) into an SB3 ``VecEnv`` of
``num_envs = n_copies * N`` slots; slot ``copy * N + agent_index`` is agent ``possible_agents
[agent_index]`` of copy ``copy``. It replaces SuperSuit (``pettingzoo_env_to_vec_env_v1`` +
``concat_vec_envs_v1``), which has no ``seed`` (``PPO(seed=...)`` crashes), never sets
``TimeLimit.truncated`` and rejects agents that die.

Spaces
    - **Observation:** the agent's ``Dict`` observation plus ``"state"``, the env's global
      ``state()`` (``state_space``) after the step, identical for every slot of a copy. It is there
      for a *centralized critic* only: **the actor must not read "state"** (it would no longer be a
      decentralized policy, and the state holds the true target, not the estimate).
    - **Action:** a flat ``Box(10,)`` per slot, ``[primitive_index, refine (9)]`` with low
      ``[0, -1 x 9]`` and high ``[14, 1 x 9]`` (from the env's ``Dict(primitive=Discrete, refine=Box)``),
      the convention of :class:`gym_uav_formation.envs.FlatActionWrapper`. ``step`` rounds the index
      to the nearest integer (``np.rint``) and clips it, and clips the refinement; only that clipped
      copy reaches the env (SB3 keeps the unclipped Gaussian sample and its log-prob). NaN or inf in
      the action of an active slot raises ``ValueError``.

Episode ends (SB3 semantics)
    - When a copy's episode ends (no agent left), every slot of that copy reports ``done=True`` with
      ``info["terminal_observation"]`` (that agent's final observation, "state" included) and
      ``info["TimeLimit.truncated"] = truncated and not terminated``; the copy is then reset
      (seed ``None``: its RNG stream goes on) and the returned observation is the reset one.
    - An agent that terminates while others go on reports ``done=True`` at that step with its
      ``terminal_observation`` and ``TimeLimit.truncated=False``. Until its copy resets, the slot is
      *absorbing*: a zero observation (**"state" included**), reward 0.0, ``done=True`` on every step
      and ``info["active"] = False``; its actions are ignored (the env rejects actions of
      terminated agents). Active slots have ``info["active"] = True`` (also on their termination step).
      Why: SB3's PPO has no loss masks, every slot yields a sample every step. With ``done=True`` on
      each absorbing step no value bootstraps across (GAE's ``next_non_terminal`` is 0, so the
      target is the reward 0 and nothing leaks into the live part of the trajectory), and with a
      constant all-zero input (the state zeroed too, so even a state-only critic recognises it) the
      critic learns V = 0 there quickly, which drives the advantages, hence the policy gradient of
      those dummy samples, to zero. The cost is wasted samples: ``n_steps`` counts them.
      When the copy ends, absorbing slots get the zero observation as ``terminal_observation`` and
      ``TimeLimit.truncated=False`` (nothing to bootstrap).

Infos (one dict per slot)
    The env's per-agent info is copied (``reward_terms``, ``step_metrics``, ``contact``, ...); the
    env's episode metrics (its ``info["episode"]``) are renamed ``info["episode_metrics"]`` and, on
    the step a copy ends, given to every slot of that copy (identical: count them once per copy).
    On a slot's done step (termination or copy end, not on absorbing steps) ``info["episode"] =
    {"r": return, "l": length, "t": seconds since the copy's worker started}`` like SB3's
    ``Monitor``, so SB3 logs ``ep_rew_mean``/``ep_len_mean`` per agent. ``info["agent"]`` and
    ``info["copy"]`` name the slot. ``reset_infos`` holds the env's per-agent reset infos.
    Do not wrap the adapter in SB3's ``VecMonitor``: it would count every absorbing step as an
    episode of length 1 and return 0.

Seeding
    :meth:`PettingZooVecEnv.seed` sets per-copy seeds ``seed + copy_index`` used by the next
    :meth:`reset` only (SB3 2.x semantics; ``PPO(seed=s)`` calls it before its first reset). Same
    seed and same actions give identical rollouts, in-process or in subprocesses.

Attribute access (``get_attr``, ``set_attr``, ``env_method``, ``env_is_wrapped``) takes *slot*
indices like any VecEnv; each distinct copy among them is touched once (a method is called once per
copy, not once per agent) and the result is repeated for that copy's slots.
"""

from __future__ import annotations

import multiprocessing as mp
import sys
import time
import traceback
import warnings
from collections.abc import Callable, Sequence
from typing import Any, Optional

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import (
    CloudpickleWrapper,
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from policies.flat_actions import FlatHybridActions

__all__ = ["PettingZooVecEnv", "make_formation_vec_env"]

STATE_KEY = "state"


class _CopyRunner:
    """One env copy: action decoding, absorbing slots, Monitor bookkeeping and auto-reset.

    Used as is in-process and inside each subprocess worker, so both modes compute the same thing.
    """

    def __init__(self, env: Any, copy_index: int) -> None:
        self.env = env
        self.copy_index = int(copy_index)
        self.agents = list(env.possible_agents)
        if not self.agents:
            raise ValueError("the env has no possible_agents")
        self.n = len(self.agents)
        first = self.agents[0]
        agent_space = env.observation_space(first)
        if not isinstance(agent_space, spaces.Dict):
            raise TypeError(f"per-agent observation space must be a gymnasium Dict, got {type(agent_space).__name__}")
        if STATE_KEY in agent_space.spaces:
            raise ValueError(f"the agent observation already has a {STATE_KEY!r} key")
        act_space = env.action_space(first)
        self.flat = FlatHybridActions(act_space)  # TypeError for any other action space
        for agent in self.agents[1:]:
            if env.observation_space(agent) != agent_space or env.action_space(agent) != act_space:
                raise ValueError(f"agent {agent} has other spaces than {first}: one shared policy needs equal spaces")
        state_space = getattr(env, "state_space", None)
        if not isinstance(state_space, spaces.Box):
            raise TypeError("the env must have a Box state_space and a state() method (global state)")
        self.obs_space = spaces.Dict({**agent_space.spaces, STATE_KEY: state_space})
        self.action_space = self.flat.space
        # the absorbing observation: zeros (clipped into the space for spaces that exclude 0)
        self.zero_obs = {k: np.clip(np.zeros(sp.shape, sp.dtype), sp.low, sp.high).astype(sp.dtype)
                         for k, sp in self.obs_space.spaces.items()}
        self.active = np.zeros(self.n, dtype=bool)
        self.ep_ret = np.zeros(self.n)
        self.ep_len = np.zeros(self.n, dtype=np.int64)
        self.t_start = time.time()
        self.needs_reset = True

    # ------------------------------------------------------------------ helpers
    def spec(self) -> dict:
        return {"agents": list(self.agents), "observation_space": self.obs_space, "action_space": self.action_space,
                "render_mode": getattr(self.env, "render_mode", None)}

    def _zero(self) -> dict:
        return {k: v.copy() for k, v in self.zero_obs.items()}

    def _stack(self, per_slot: list) -> dict:
        return {k: np.stack([o[k] for o in per_slot]).astype(sp.dtype, copy=False)
                for k, sp in self.obs_space.spaces.items()}

    def _with_state(self, obs: dict, state: np.ndarray) -> dict:
        out = {k: np.asarray(v) for k, v in obs.items()}
        out[STATE_KEY] = np.array(state, dtype=self.obs_space[STATE_KEY].dtype)
        return out

    # ------------------------------------------------------------------ API
    def reset(self, seed: Optional[int] = None, options: Optional[dict] = None):
        kwargs = {"options": options} if options else {}
        obs, infos = self.env.reset(seed=seed, **kwargs)
        state = self.env.state()
        live = set(self.env.agents)
        self.active[:] = [a in live for a in self.agents]
        self.ep_ret[:] = 0.0
        self.ep_len[:] = 0
        self.needs_reset = False
        per_slot = [self._with_state(obs[a], state) if self.active[i] else self._zero() for i, a in enumerate(self.agents)]
        infos = infos or {}
        return self._stack(per_slot), [dict(infos.get(a, {})) for a in self.agents]

    def decode(self, actions: np.ndarray) -> dict:
        """Flat (N, 1 + k) actions -> the env's per-agent dicts, for the live agents only (index rounded
        and clipped, refinement clipped)."""
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.n,) + self.action_space.shape:
            raise ValueError(f"actions of copy {self.copy_index} must have shape {(self.n,) + self.action_space.shape}, got {a.shape}")
        out = {}
        for i, agent in enumerate(self.agents):
            if not self.active[i]:
                continue  # absorbing slot: its action is ignored
            out[agent] = self.flat.decode(a[i], f"slot {self.copy_index * self.n + i} ({agent})")
        return out

    def step(self, actions: np.ndarray):
        if self.needs_reset:
            raise RuntimeError("call reset() before step()")
        env_actions = self.decode(actions)
        was_active = self.active.copy()
        obs, rewards, terms, truncs, env_infos = self.env.step(env_actions)
        state = self.env.state()
        still = set(self.env.agents)
        episode_over = not still
        elapsed = round(time.time() - self.t_start, 6)

        per_slot, rews, dones, infos = [], np.zeros(self.n, dtype=np.float32), np.zeros(self.n, dtype=bool), []
        episode_metrics = None
        for i, agent in enumerate(self.agents):
            if not was_active[i]:
                per_slot.append(self._zero())
                dones[i] = True
                infos.append({"active": False, "TimeLimit.truncated": False, "agent": agent, "copy": self.copy_index})
                continue
            info = dict(env_infos.get(agent, {}))
            env_episode = info.pop("episode", None)
            if env_episode is not None:
                info["episode_metrics"] = env_episode
                episode_metrics = env_episode
            r = float(rewards.get(agent, 0.0))
            rews[i] = r
            self.ep_ret[i] += r
            self.ep_len[i] += 1
            terminated, truncated = bool(terms.get(agent, False)), bool(truncs.get(agent, False))
            done = terminated or truncated or agent not in still
            o = self._with_state(obs[agent], state) if agent in obs else self._zero()
            info.update(active=True, agent=agent, copy=self.copy_index, **{"TimeLimit.truncated": truncated and not terminated})
            if done:
                info["terminal_observation"] = o
                info["episode"] = {"r": round(float(self.ep_ret[i]), 6), "l": int(self.ep_len[i]), "t": elapsed}
                self.active[i] = False
                dones[i] = True
                per_slot.append(self._zero())
            else:
                per_slot.append(o)
            infos.append(info)

        reset_infos = None
        if episode_over:
            if episode_metrics is None and hasattr(self.env, "episode_metrics"):
                episode_metrics = self.env.episode_metrics()
            for i, info in enumerate(infos):
                info.setdefault("terminal_observation", self._zero())  # absorbing slots
                if episode_metrics is not None:
                    info.setdefault("episode_metrics", dict(episode_metrics))
            stacked, reset_infos = self.reset()
        else:
            stacked = self._stack(per_slot)
        return stacked, rews, dones, infos, reset_infos

    def get_attr(self, name: str) -> Any:
        return getattr(self.env, name)

    def set_attr(self, name: str, value: Any) -> None:
        setattr(self.env, name, value)

    def env_method(self, name: str, args: tuple, kwargs: dict) -> Any:
        return getattr(self.env, name)(*args, **kwargs)

    def is_wrapped(self, wrapper_class: type) -> bool:
        env, seen = self.env, set()
        while env is not None and id(env) not in seen:
            if isinstance(env, wrapper_class):
                return True
            seen.add(id(env))
            env = getattr(env, "env", None)
        return False

    def render(self) -> Any:
        return self.env.render()

    def close(self) -> None:
        self.env.close()


def _worker(remote, parent_remote, env_fn_wrapper: CloudpickleWrapper, copy_index: int) -> None:
    """Subprocess loop: every command is answered with ``(ok, payload)``; errors travel back."""
    parent_remote.close()
    if "torch" in sys.modules:  # env workers need no torch threads (see FACTS: one thread per process)
        sys.modules["torch"].set_num_threads(1)
    runner = None
    while True:
        try:
            cmd, data = remote.recv()
        except (EOFError, KeyboardInterrupt):
            break
        try:
            if cmd == "init":
                runner = _CopyRunner(env_fn_wrapper.var(), copy_index)
                result = runner.spec()
            elif cmd == "close":
                if runner is not None:
                    runner.close()
                remote.send((True, None))
                break
            elif cmd == "reset":
                result = runner.reset(*data)
            elif cmd == "step":
                result = runner.step(data)
            elif cmd == "get_attr":
                result = runner.get_attr(data)
            elif cmd == "set_attr":
                result = runner.set_attr(*data)
            elif cmd == "env_method":
                result = runner.env_method(*data)
            elif cmd == "is_wrapped":
                result = runner.is_wrapped(data)
            elif cmd == "render":
                result = runner.render()
            else:
                raise NotImplementedError(f"unknown command {cmd!r}")
            remote.send((True, result))
        except Exception as exc:  # noqa: BLE001 - forwarded to the parent, which re-raises it
            tb = traceback.format_exc()
            try:
                remote.send((False, (exc, tb)))
            except Exception:  # noqa: BLE001 - the exception itself does not pickle
                remote.send((False, (RuntimeError(f"{type(exc).__name__}: {exc}"), tb)))
    remote.close()


class PettingZooVecEnv(VecEnv):
    """SB3 ``VecEnv`` over PettingZoo ``ParallelEnv`` copies: one slot per agent, one shared policy.

    See the module docstring for the spaces, the episode-end and absorbing-slot semantics, the infos
    and seeding.

    Args:
        env_fns: factories (no arguments) of the env copies; all must have the same agents and
            spaces. Cloudpickled for subprocess workers (e.g. ``functools.partial(FormationTrackingEnv,
            num_uavs=4)`` or a lambda).
        subprocess: run each copy in its own subprocess worker (multiprocessing Pipe, like SB3's
            ``SubprocVecEnv``); default in-process, one copy after the other.
        start_method: multiprocessing start method; implies ``subprocess=True``. Default
            ``"forkserver"`` where available, else ``"spawn"`` (``fork`` is unsafe with torch threads);
            both need the main script's code under ``if __name__ == "__main__":``. Exceptions raised
            in a worker are re-raised in the parent with the worker's traceback attached.
    """

    def __init__(self, env_fns: Sequence[Callable[[], Any]], subprocess: bool = False,
                 start_method: Optional[str] = None) -> None:
        env_fns = list(env_fns)
        if not env_fns:
            raise ValueError("env_fns must hold at least one env factory")
        self.n_copies = len(env_fns)
        self.subprocess = bool(subprocess or start_method is not None)
        self.closed = False
        self.waiting = False
        self._actions: Optional[np.ndarray] = None
        self._runners: list[_CopyRunner] = []
        self.remotes: list = []
        self.processes: list = []
        if self.subprocess:
            if start_method is None:
                start_method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
            ctx = mp.get_context(start_method)
            pipes = [ctx.Pipe() for _ in env_fns]
            for c, ((remote, work_remote), fn) in enumerate(zip(pipes, env_fns)):
                proc = ctx.Process(target=_worker, args=(work_remote, remote, CloudpickleWrapper(fn), c), daemon=True)
                proc.start()
                work_remote.close()
                self.remotes.append(remote)
                self.processes.append(proc)
            try:
                specs = self._call_all("init", [None] * self.n_copies)
            except BaseException:
                self._shutdown()
                raise
        else:
            self._runners = [_CopyRunner(fn(), c) for c, fn in enumerate(env_fns)]
            specs = [r.spec() for r in self._runners]
        first = specs[0]
        for c, spec in enumerate(specs[1:], start=1):
            if spec["agents"] != first["agents"] or spec["observation_space"] != first["observation_space"] \
                    or spec["action_space"] != first["action_space"]:
                self.close()
                raise ValueError(f"env copy {c} differs from copy 0 in its agents or spaces")
        self.possible_agents: list[str] = list(first["agents"])
        self.num_agents = len(self.possible_agents)
        super().__init__(self.n_copies * self.num_agents, first["observation_space"], first["action_space"])

    # ------------------------------------------------------------------ slots
    def slot_index(self, copy: int, agent: int | str) -> int:
        """Slot of ``agent`` (index or name) in env copy ``copy``: ``copy * N + agent_index``."""
        i = self.possible_agents.index(agent) if isinstance(agent, str) else int(agent)
        return int(copy) * self.num_agents + i

    def slot_agent(self, slot: int) -> tuple[int, str]:
        """``(copy, agent_name)`` of a slot."""
        c, i = divmod(int(slot), self.num_agents)
        return c, self.possible_agents[i]

    def _copies_of(self, indices: VecEnvIndices) -> tuple[list[int], list[int]]:
        slots = list(self._get_indices(indices))
        copies = [s // self.num_agents for s in slots]
        return slots, copies

    # ------------------------------------------------------------------ transport
    def _call(self, copy: int, cmd: str, data: Any = None) -> Any:
        return self._call_many([copy], cmd, [data])[0]

    def _call_all(self, cmd: str, data: list) -> list:
        return self._call_many(list(range(self.n_copies)), cmd, data)

    def _call_many(self, copies: list[int], cmd: str, data: list) -> list:
        if self.closed:
            raise RuntimeError("the PettingZooVecEnv is closed")
        if not self.subprocess:
            out = []
            for c, d in zip(copies, data):
                r = self._runners[c]
                if cmd == "reset":
                    out.append(r.reset(*d))
                elif cmd == "step":
                    out.append(r.step(d))
                elif cmd == "get_attr":
                    out.append(r.get_attr(d))
                elif cmd == "set_attr":
                    out.append(r.set_attr(*d))
                elif cmd == "env_method":
                    out.append(r.env_method(*d))
                elif cmd == "is_wrapped":
                    out.append(r.is_wrapped(d))
                elif cmd == "render":
                    out.append(r.render())
                else:
                    raise NotImplementedError(cmd)
            return out
        for c, d in zip(copies, data):
            self._send(c, (cmd, d))
        return self._receive(copies)

    def _send(self, copy: int, message: tuple) -> None:
        try:
            self.remotes[copy].send(message)
        except (BrokenPipeError, ConnectionResetError, EOFError) as exc:
            raise RuntimeError(f"the worker of env copy {copy} has died (see its traceback above)") from exc

    def _receive(self, copies: list[int]) -> list:
        """Replies of the given copies' workers; every pipe is drained before an error is raised."""
        replies, dead = [], None
        for c in copies:
            try:
                replies.append(self.remotes[c].recv())
            except (EOFError, ConnectionResetError, BrokenPipeError) as exc:
                replies.append(None)
                dead = dead or (c, exc)
        if dead is not None:
            raise RuntimeError(f"the worker of env copy {dead[0]} has died (with start_method 'spawn' or "
                               "'forkserver' the main script needs an `if __name__ == '__main__':` guard)") from dead[1]
        for c, (ok, payload) in zip(copies, replies):
            if not ok:
                exc, tb = payload
                if hasattr(exc, "add_note"):
                    exc.add_note(f"raised in the worker of env copy {c}:\n{tb}")
                raise exc
        return [payload for _, payload in replies]

    # ------------------------------------------------------------------ VecEnv API
    def reset(self) -> VecEnvObs:
        n = self.num_agents
        data = [(self._seeds[c * n], self._options[c * n] or None) for c in range(self.n_copies)]
        results = self._call_all("reset", data)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [info for _, infos in results for info in infos]
        return self._concat([obs for obs, _ in results])

    def step_async(self, actions: np.ndarray) -> None:
        a = np.asarray(actions)
        if a.shape != (self.num_envs,) + self.action_space.shape:
            raise ValueError(f"actions must have shape {(self.num_envs,) + self.action_space.shape}, got {a.shape}")
        n = self.num_agents
        chunks = [a[c * n:(c + 1) * n] for c in range(self.n_copies)]
        if self.subprocess:
            if self.closed:
                raise RuntimeError("the PettingZooVecEnv is closed")
            for c, chunk in enumerate(chunks):
                self._send(c, ("step", chunk))
        else:
            self._actions = chunks
        self.waiting = True

    def step_wait(self) -> VecEnvStepReturn:
        try:
            if self.subprocess:
                results = self._receive(list(range(self.n_copies)))
            else:
                chunks, self._actions = self._actions, None
                if chunks is None:
                    raise RuntimeError("step_wait() without step_async()")
                results = [r.step(chunk) for r, chunk in zip(self._runners, chunks)]
        finally:
            self.waiting = False
        n = self.num_agents
        for c, res in enumerate(results):
            if res[4] is not None:
                self.reset_infos[c * n:(c + 1) * n] = res[4]
        obs = self._concat([res[0] for res in results])
        rewards = np.concatenate([res[1] for res in results]).astype(np.float32)
        dones = np.concatenate([res[2] for res in results]).astype(bool)
        infos = [info for res in results for info in res[3]]
        return obs, rewards, dones, infos

    def _concat(self, per_copy: list[dict]) -> dict:
        if len(per_copy) == 1:
            return per_copy[0]
        return {k: np.concatenate([o[k] for o in per_copy]) for k in self.observation_space.spaces}

    def seed(self, seed: Optional[int] = None) -> list[int]:
        """Per-copy seeds ``seed + copy_index`` for the next :meth:`reset` (a random base when ``None``).

        Returns the per-copy seeds (one per copy, not one per slot)."""
        if seed is None:
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))
        copy_seeds = [int(seed) + c for c in range(self.n_copies)]
        self._seeds = [copy_seeds[s // self.num_agents] for s in range(self.num_envs)]
        return copy_seeds

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        """Reset options for the next :meth:`reset`: one dict for all, or one per *copy* (or per slot,
        in which case the first slot of each copy counts)."""
        if isinstance(options, (list, tuple)) and len(options) == self.n_copies and self.n_copies != self.num_envs:
            options = [options[s // self.num_agents] for s in range(self.num_envs)]
        super().set_options(options)

    def close(self) -> None:
        if self.closed:
            return
        if self.subprocess:
            self._shutdown()
        else:
            for r in self._runners:
                r.close()
        self.closed = True

    def _shutdown(self) -> None:
        if self.waiting:
            for remote in self.remotes:
                try:
                    remote.recv()
                except (EOFError, OSError):
                    pass
            self.waiting = False
        for remote in self.remotes:
            try:
                remote.send(("close", None))
            except (BrokenPipeError, OSError):
                pass
        for remote in self.remotes:
            try:
                if remote.poll(10):
                    remote.recv()
            except (EOFError, OSError):
                pass
        for proc in self.processes:
            proc.join(timeout=10)
            if proc.is_alive():
                proc.terminate()
                proc.join()
        for remote in self.remotes:
            remote.close()
        self.closed = True

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Attribute of the env of each slot's copy (fetched once per copy)."""
        slots, copies = self._copies_of(indices)
        unique = sorted(set(copies))
        values = dict(zip(unique, self._call_many(unique, "get_attr", [attr_name] * len(unique))))
        return [values[c] for c in copies]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute on the env of each slot's copy (once per copy)."""
        _, copies = self._copies_of(indices)
        unique = sorted(set(copies))
        self._call_many(unique, "set_attr", [(attr_name, value)] * len(unique))

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Call a method of the env of each slot's copy, once per copy; the result is repeated per slot."""
        _, copies = self._copies_of(indices)
        unique = sorted(set(copies))
        results = self._call_many(unique, "env_method", [(method_name, method_args, method_kwargs)] * len(unique))
        values = dict(zip(unique, results))
        return [values[c] for c in copies]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """Whether each slot's env is (or wraps, through ``.env``) an instance of ``wrapper_class``."""
        _, copies = self._copies_of(indices)
        unique = sorted(set(copies))
        values = dict(zip(unique, self._call_many(unique, "is_wrapped", [wrapper_class] * len(unique))))
        return [values[c] for c in copies]

    def get_images(self) -> Sequence[Optional[np.ndarray]]:
        """One frame per slot (each copy rendered once; its slots share the frame)."""
        if self.render_mode != "rgb_array":
            warnings.warn(f"The render mode is {self.render_mode}, but get_images() needs 'rgb_array'.")
            return [None] * self.num_envs
        frames = self._call_all("render", [None] * self.n_copies)
        return [frames[s // self.num_agents] for s in range(self.num_envs)]

    def render(self, mode: Optional[str] = None) -> Optional[np.ndarray]:
        """The frame of copy 0 when the envs were built with ``render_mode="rgb_array"`` (else SB3's
        default behaviour)."""
        if self.render_mode == "rgb_array" and (mode is None or mode == "rgb_array"):
            return self._call(0, "render")
        return super().render(mode)


def make_formation_vec_env(n_copies: int = 1, *, subprocess: bool = False, start_method: Optional[str] = None,
                           seed: Optional[int] = None, **env_kwargs: Any) -> PettingZooVecEnv:
    """``n_copies`` :class:`~gym_uav_formation.envs.FormationTrackingEnv` copies (same ``env_kwargs``)
    as a :class:`PettingZooVecEnv`; ``seed`` is passed to :meth:`PettingZooVecEnv.seed`."""
    import functools

    from gym_uav_formation.envs import FormationTrackingEnv

    venv = PettingZooVecEnv([functools.partial(FormationTrackingEnv, **env_kwargs) for _ in range(int(n_copies))],
                            subprocess=subprocess, start_method=start_method)
    if seed is not None:
        venv.seed(seed)
    return venv
