"""Ray RLlib trainer (policies.rllib): env checks, inactive agents, one PPO iteration, checkpoints, SB3 parity.

Needs the ``rllib`` extra, which pins gymnasium 1.2.2, so ``.ci/run`` runs this file in ``.venv-rllib``;
in the main venv (no Ray) it is skipped.
"""

import numpy as np
import pytest

ray = pytest.importorskip("ray")
torch = pytest.importorskip("torch")

from gymnasium import spaces  # noqa: E402
from pettingzoo.utils.env import ParallelEnv  # noqa: E402
from ray.rllib.core.columns import Columns  # noqa: E402
from ray.rllib.env.multi_agent_episode import MultiAgentEpisode  # noqa: E402
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv  # noqa: E402
from ray.rllib.utils.pre_checks.env import check_multiagent_environments  # noqa: E402

from gym_uav_formation.controllers import make_controller  # noqa: E402
from gym_uav_formation.envs import FormationTrackingEnv  # noqa: E402
from policies.mappo import MAPPO  # noqa: E402
from policies.rllib.algorithm import MODULE_ID, ppo_config, restore  # noqa: E402
from policies.rllib.controller import load_module  # noqa: E402
from policies.rllib.env import FormationRLlibEnv, make_env  # noqa: E402
from policies.rllib.inactive import InactiveAgentsWrapper  # noqa: E402
from policies.rllib.module import GraphMAPPORLModule, copy_rllib_to_sb3, copy_sb3_to_rllib, policy_kwargs_of  # noqa: E402
from policies.vec_env import make_formation_vec_env  # noqa: E402

torch.set_num_threads(1)
TINY = dict(scenario="paper-low", num_uavs=3, obstacles="low", dynamics="kinematic", max_steps=24)


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
    yield
    ray.shutdown()


def batch_of(obs: dict, agents: list) -> dict:
    return {k: torch.as_tensor(np.stack([obs[a][k] for a in agents])) for k in obs[agents[0]]}


class ScriptedEnv(ParallelEnv):
    """Three agents; ``a0`` terminates at step 2, the others are truncated at step 4 (the time limit)."""

    metadata = {"name": "scripted"}

    def __init__(self):
        self.possible_agents = ["a0", "a1", "a2"]
        self.state_space = spaces.Box(-1, 1, (2,), np.float32)
        self._obs = spaces.Dict({"x": spaces.Box(-10, 10, (1,), np.float32)})
        self._act = spaces.Dict({"primitive": spaces.Discrete(3), "refine": spaces.Box(-1, 1, (2,), np.float32)})

    def observation_space(self, agent):
        return self._obs

    def action_space(self, agent):
        return self._act

    def state(self):
        return np.full(2, 0.5, np.float32)

    def reset(self, seed=None, options=None):
        self.t, self.agents = 0, list(self.possible_agents)
        return {a: {"x": np.array([1.0], np.float32)} for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        assert set(actions) == set(self.agents), "actions of agents that left must not reach the env"
        self.t += 1
        term = {a: a == "a0" and self.t == 2 for a in self.agents}
        trunc = {a: self.t == 4 for a in self.agents}
        obs = {a: {"x": np.array([float(self.t)], np.float32)} for a in self.agents}
        rew = {a: -1.0 for a in self.agents}
        self.agents = [a for a in self.agents if not (term[a] or trunc[a])]
        return obs, rew, term, trunc, {a: {} for a in obs}


def run_episode(env) -> MultiAgentEpisode:
    obs, infos = env.reset(seed=0)
    episode = MultiAgentEpisode(observation_space=env.observation_spaces if hasattr(env, "observation_spaces") else None,
                                action_space=env.action_spaces if hasattr(env, "action_spaces") else None,
                                agent_module_ids={a: MODULE_ID for a in env.possible_agents})
    episode.add_env_reset(observations=obs, infos=infos)
    term, trunc = {}, {}
    while not episode.is_done:  # as RLlib's env runner: actions for the agents that got an observation and go on
        actions = {a: np.zeros(3, np.float32) for a in obs if not (term.get(a) or trunc.get(a))}
        obs, rew, term, trunc, infos = env.step(actions)
        episode.add_env_step(observations=obs, actions=actions, rewards=rew, infos=infos, terminateds=term, truncateds=trunc)
    return episode


def test_crashed_agents_stay_inactive_so_rllib_bootstraps_the_survivors():
    env = FormationRLlibEnv(InactiveAgentsWrapper(ScriptedEnv()))
    assert env.agents == ["a0", "a1", "a2"] and env.possible_agents == ["a0", "a1", "a2"]
    obs, _ = env.reset(seed=0)
    assert set(obs["a0"]) == {"x", "state"}
    env.step({a: np.zeros(3, np.float32) for a in obs})
    obs, rew, term, trunc, infos = env.step({a: np.zeros(3, np.float32) for a in obs})  # a0 crashes here
    assert rew["a0"] == -1.0 and not term["a0"] and infos["a0"]["active"] is False
    assert not obs["a0"]["x"].any() and not obs["a0"]["state"].any()  # the absorbing zero observation
    obs, rew, term, trunc, infos = env.step({a: np.zeros(3, np.float32) for a in obs})
    assert rew["a0"] == 0.0 and set(obs) == {"a0", "a1", "a2"}
    obs, rew, term, trunc, infos = env.step({a: np.zeros(3, np.float32) for a in obs})  # the time limit
    assert trunc == {"a0": False, "a1": False, "a2": False, "__all__": True} and not term["__all__"]
    assert env.agents == []
    episode = run_episode(FormationRLlibEnv(InactiveAgentsWrapper(ScriptedEnv())))
    assert episode.is_truncated and not episode.is_terminated
    for agent in ("a1", "a2", "a0"):
        assert episode.agent_episodes[agent].is_truncated and not episode.agent_episodes[agent].is_terminated

    # the failure mode it fixes: agents that leave early make RLlib terminate the survivors too
    class Plain(ParallelPettingZooEnv):
        def __init__(self, env):
            super().__init__(env)
            self.observation_spaces = {a: env.observation_space(a) for a in env.possible_agents}
            self.action_spaces = {a: spaces.Box(-1, 1, (3,), np.float32) for a in env.possible_agents}

        def step(self, actions):
            return super().step({a: {"primitive": 0, "refine": np.zeros(2, np.float32)} for a in actions})

    bare = run_episode(Plain(ScriptedEnv()))
    assert bare.agent_episodes["a1"].is_terminated  # not bootstrapped although it only hit the time limit

    class NoCrash(ScriptedEnv):  # every agent flies to the time limit
        def step(self, actions):
            self.t += 1
            obs = {a: {"x": np.array([float(self.t)], np.float32)} for a in self.agents}
            trunc = {a: self.t == 4 for a in self.agents}
            self.agents = [] if self.t == 4 else self.agents
            return obs, {a: -1.0 for a in obs}, {a: False for a in obs}, trunc, {a: {} for a in obs}

    assert run_episode(Plain(NoCrash())).agent_episodes["a1"].is_terminated  # ray 2.60: even then
    ours = run_episode(FormationRLlibEnv(InactiveAgentsWrapper(NoCrash())))
    assert all(e.is_truncated and not e.is_terminated for e in ours.agent_episodes.values())


def test_env_passes_rllib_multiagent_check_and_keeps_agent_order(monkeypatch):
    env = make_env(TINY)
    check_multiagent_environments(env)
    assert env.possible_agents == ["uav_0", "uav_1", "uav_2"] == env.agents
    space = env.get_observation_space("uav_0")
    assert "state" in space.spaces and "primitive_mask" in space.spaces
    assert env.get_action_space("uav_0").shape == (10,)
    calls = []
    monkeypatch.setattr(env.par_env, "render", lambda *args: calls.append(args))
    env.render()
    assert calls == [()]  # PettingZoo's render() takes no argument; RLlib's wrapper passed one
    with pytest.raises(ValueError, match="NaN"):
        env.step({a: np.full(10, np.nan, np.float32) for a in env.agents})
    env.close()


def test_sb3_and_rllib_networks_give_the_same_distribution_both_ways():
    venv = make_formation_vec_env(1, seed=0, **TINY)
    model = MAPPO(venv, n_steps=8, batch_size=24, seed=0)
    sb3 = model.policy
    env = make_env(TINY)
    obs, _ = env.reset(seed=3)
    module = GraphMAPPORLModule(observation_space=env.get_observation_space("uav_0"),
                                action_space=env.get_action_space("uav_0"),
                                model_config={"policy_kwargs": policy_kwargs_of(sb3)})
    copy_sb3_to_rllib(sb3, module)
    batch = batch_of(obs, env.agents)
    g = torch.Generator().manual_seed(0)
    actions = torch.cat([torch.randint(0, 15, (3, 1), generator=g).float(), torch.randn(3, 9, generator=g) * 0.3], 1)
    with torch.no_grad():
        ref = sb3.get_distribution(batch)
        inputs = module.forward_exploration({Columns.OBS: batch})[Columns.ACTION_DIST_INPUTS]
        dist = module.get_exploration_action_dist_cls().from_logits(inputs)
        torch.testing.assert_close(dist.logp(actions), ref.log_prob(actions))
        torch.testing.assert_close(dist.entropy(), ref.entropy())
        torch.testing.assert_close(dist.to_deterministic().sample(), ref.mode())
        torch.testing.assert_close(module.compute_values({Columns.OBS: batch}), sb3.predict_values(batch).squeeze(-1))
    # and back: perturb the module, copy into a fresh SB3 policy of the same architecture
    with torch.no_grad():
        module.policy.action_net.bias.add_(1.0)
    other = MAPPO(venv, n_steps=8, batch_size=24, seed=1).policy
    copy_rllib_to_sb3(module, other)
    with torch.no_grad():
        back = other.get_distribution(batch)
        inputs = module.forward_inference({Columns.OBS: batch})[Columns.ACTION_DIST_INPUTS]
        torch.testing.assert_close(module.get_inference_action_dist_cls().from_logits(inputs).logp(actions),
                                   back.log_prob(actions))
    venv.close()
    env.close()


def test_one_ppo_iteration_checkpoint_round_trip_and_eval_controller(local_ray, tmp_path, monkeypatch):
    algo = ppo_config(TINY, num_env_runners=1, rollout_fragment_length=24, train_batch_size=144, minibatch_size=72,
                      num_epochs=2, seed=0).build_algo()
    before = {k: v.clone() for k, v in algo.get_module(MODULE_ID).policy.state_dict().items()}
    result = algo.train()
    learner = result["learners"][MODULE_ID]
    assert np.isfinite(learner["policy_loss"]) and learner["vf_loss"] < 100  # ValueNorm: normalized value targets
    module = algo.get_module(MODULE_ID)
    after = module.policy.state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before if "weight" in k)  # it learned something
    assert float(module.policy.value_normalizer.debiasing_term) > 0  # the return statistics were updated
    path = algo.save_to_path(str(tmp_path / "ckpt"))
    env = make_env(TINY)
    obs, _ = env.reset(seed=5)
    batch = {Columns.OBS: batch_of(obs, env.agents)}
    restored = load_module(path)
    with torch.no_grad():
        a = module.forward_inference(batch)[Columns.ACTION_DIST_INPUTS]
        b = restored.forward_inference(batch)[Columns.ACTION_DIST_INPUTS]
    torch.testing.assert_close(a, b)
    algo.stop()
    # a resumed algorithm samples with the restored weights on its remote env runner too
    resumed = ppo_config(TINY, num_env_runners=1, rollout_fragment_length=24, train_batch_size=144, minibatch_size=72,
                         num_epochs=2, seed=1).build_algo()
    restore(resumed, path)
    remote = resumed.env_runner_group.foreach_env_runner(
        lambda runner: runner.module[MODULE_ID].policy.action_net.weight.detach().numpy().copy(), local_env_runner=False)
    np.testing.assert_allclose(remote[0], module.policy.action_net.weight.detach().numpy())
    resumed.stop()
    # the checkpoint directory is a controller spec (resolved through the entry-point group), relative too
    monkeypatch.chdir(tmp_path)
    controller = make_controller("ckpt")
    bare = FormationTrackingEnv(**TINY)
    o, _ = bare.reset(seed=5)
    act = controller.act({k: o[k] for k in bare.agents})
    assert set(act) == set(bare.agents) and all(0 <= act[k]["primitive"] < 15 for k in act)
    bare.step(act)
    bare.close()
    env.close()
