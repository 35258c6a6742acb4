"""PettingZooVecEnv: the PettingZoo -> stable-baselines3 VecEnv adapter (policies/vec_env.py)."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from gym_uav_formation.envs import FormationTrackingEnv
from gym_uav_formation.sim import CylinderField
from policies.vec_env import PettingZooVecEnv, make_formation_vec_env

N_PRIM = 15
PREV_ONEHOT = slice(12, 12 + N_PRIM)  # obs["self"]: [v, p0, v0, grad f (12), onehot(prev primitive) (15), prev refine (9)]
PREV_REFINE = slice(12 + N_PRIM, 12 + N_PRIM + 9)


def factory(**kw):
    base = dict(num_uavs=3, dynamics="kinematic", sensing=None, max_steps=6, num_obstacles=0)
    base.update(kw)
    return functools.partial(FormationTrackingEnv, **base)


def flat(n, prim=7.0, refine=0.0):
    return np.tile(np.array([prim] + [refine] * 9, dtype=np.float32), (n, 1))


def slot(obs, i):
    return {k: v[i] for k, v in obs.items()}


def with_state(env, agent_obs):
    return {**agent_obs, "state": env.state()}


def assert_obs_equal(a, b):
    assert set(a) == set(b)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def assert_in_space(venv, obs):
    for i in range(venv.num_envs):
        for k, sp in venv.observation_space.spaces.items():
            assert obs[k][i].dtype == sp.dtype, k
            assert sp.contains(obs[k][i]), (k, i)


def obstacle_factory(seed, **kw):
    """A cylinder 3 m straight ahead of uav_0's start (for that seed), collisions terminate."""
    probe = FormationTrackingEnv(**{**factory().keywords, **kw})
    probe.reset(seed=seed)
    x, y, _ = probe.world.state.pos[0]
    probe.close()
    fn = factory(collision_terminates=True, obstacles=CylinderField.from_rows([(x + 3.0, y, 0.4, 6.0)]), **kw)
    fn.keywords.pop("num_obstacles")
    return fn


# ---------------------------------------------------------------------------------------------- spaces


def test_slots_and_spaces():
    venv = PettingZooVecEnv([factory(), factory()])
    ref = factory()()
    try:
        assert venv.num_envs == 6 and venv.n_copies == 2 and venv.num_agents == 3
        assert venv.possible_agents == ["uav_0", "uav_1", "uav_2"]
        assert venv.slot_index(1, "uav_2") == 5 and venv.slot_index(0, 1) == 1 and venv.slot_agent(4) == (1, "uav_1")
        agent_space = ref.observation_space("uav_0")
        assert set(venv.observation_space.spaces) == set(agent_space.spaces) | {"state"}
        for k, sp in agent_space.spaces.items():
            assert venv.observation_space[k] == sp
        assert venv.observation_space["state"] == ref.state_space
        act = venv.action_space
        assert act.shape == (10,) and act.dtype == np.float32
        np.testing.assert_array_equal(act.low, [0.0] + [-1.0] * 9)
        np.testing.assert_array_equal(act.high, [14.0] + [1.0] * 9)

        assert venv.seed(3) == [3, 4]
        obs = venv.reset()
        assert_in_space(venv, obs)
        assert all(v.shape[0] == 6 for v in obs.values())
        np.testing.assert_array_equal(obs["state"][0], obs["state"][2])  # one global state per copy
        assert len(venv.reset_infos) == 6 and "step_metrics" in venv.reset_infos[0]
        rng = np.random.default_rng(0)
        for _ in range(4):
            act = rng.uniform(-3, 17, (6, 10))  # out-of-range indices and refinements are clipped ...
            act[:, 4:] = rng.uniform(-0.3, 0.3, (6, 6))  # ... at speeds (<= 3.9 m/s) that do not crash in 2 s
            obs, rew, done, infos = venv.step(act.astype(np.float32))
            assert_in_space(venv, obs)
            assert rew.shape == (6,) and rew.dtype == np.float32
            assert done.shape == (6,) and done.dtype == bool and not done.any()
            assert isinstance(infos, list) and len(infos) == 6
            assert [i["agent"] for i in infos] == ["uav_0", "uav_1", "uav_2"] * 2
            assert [i["copy"] for i in infos] == [0, 0, 0, 1, 1, 1]
            assert all(i["active"] and not i["TimeLimit.truncated"] for i in infos)
            assert {"reward_terms", "step_metrics"} <= set(infos[0])
            np.testing.assert_allclose(sum(infos[0]["reward_terms"].values()), rew[0], rtol=1e-5, atol=1e-4)
    finally:
        venv.close()
        ref.close()


def test_rejects_mismatched_copies():
    with pytest.raises(ValueError, match="differs"):
        PettingZooVecEnv([factory(num_uavs=3), factory(num_uavs=2)])
    with pytest.raises(ValueError):
        PettingZooVecEnv([])


# ---------------------------------------------------------------------------------------------- actions


def test_clipped_action_reaches_env():
    venv = PettingZooVecEnv([factory()])
    try:
        venv.seed(0)
        venv.reset()
        actions = np.stack([
            np.array([20.7] + [3.0] * 9),     # index above the range, refinement above [-1, 1]
            np.array([-4.2] + [-3.0] * 9),    # below
            np.array([6.6] + [0.25, -0.5] + [1.7] * 7),  # rounded to 7; partly out of range
        ]).astype(np.float32)
        sent = actions.copy()
        obs, _, _, _ = venv.step(actions)  # the env raises on refinements outside [-1, 1]: no exception here
        np.testing.assert_array_equal(actions, sent)  # the caller's (SB3's stored) action is not modified
        prev = obs["self"]
        assert np.argmax(prev[0, PREV_ONEHOT]) == 14 and prev[0, PREV_ONEHOT].sum() == 1.0
        np.testing.assert_array_equal(prev[0, PREV_REFINE], np.ones(9))
        assert np.argmax(prev[1, PREV_ONEHOT]) == 0
        np.testing.assert_array_equal(prev[1, PREV_REFINE], -np.ones(9))
        assert np.argmax(prev[2, PREV_ONEHOT]) == 7
        np.testing.assert_allclose(prev[2, PREV_REFINE], [0.25, -0.5] + [1.0] * 7)

        bad = flat(3)
        bad[1, 4] = np.nan
        with pytest.raises(ValueError, match="NaN"):
            venv.step(bad)
        with pytest.raises(ValueError, match="shape"):
            venv.step(np.zeros((2, 10), dtype=np.float32))
        venv.step(flat(3))  # still usable
    finally:
        venv.close()


# ---------------------------------------------------------------------------------------------- episode ends


def test_truncation_ends_copy_with_terminal_obs_and_auto_reset():
    fns = [factory(max_steps=3), factory(max_steps=5)]
    venv = PettingZooVecEnv(fns)
    refs = [fn() for fn in fns]
    try:
        venv.seed(11)
        obs = venv.reset()
        ref_obs = [r.reset(seed=11 + c)[0] for c, r in enumerate(refs)]
        for c in range(2):
            for i, a in enumerate(venv.possible_agents):
                assert_obs_equal(slot(obs, 3 * c + i), with_state(refs[c], ref_obs[c][a]))
        rng = np.random.default_rng(1)
        returns = np.zeros(6)
        for t in range(1, 4):
            actions = np.concatenate([rng.uniform(0, 14, (6, 1)), rng.uniform(-1, 1, (6, 9))], axis=1).astype(np.float32)
            obs, rew, done, infos = venv.step(actions)
            returns += rew
            steps = [r.step({a: {"primitive": int(np.rint(actions[3 * c + i, 0])), "refine": actions[3 * c + i, 1:]}
                             for i, a in enumerate(r.agents)}) for c, r in enumerate(refs)]
            if t < 3:
                assert not done.any()
                continue
            # copy 0 truncates at step 3: every slot of it is done, copy 1 goes on
            np.testing.assert_array_equal(done, [True] * 3 + [False] * 3)
            ref_final, ref_rew = steps[0][0], steps[0][1]
            fresh = refs[0].reset()[0]  # the copy's next episode: its RNG stream goes on (no re-seeding)
            for i, a in enumerate(venv.possible_agents):
                info = infos[i]
                assert info["TimeLimit.truncated"] is True and info["active"] is True
                assert_obs_equal(info["terminal_observation"], {**ref_final[a], "state": info["terminal_observation"]["state"]})
                assert info["episode"]["l"] == 3
                assert info["episode"]["r"] == pytest.approx(returns[i], rel=1e-5, abs=1e-3)
                assert rew[i] == pytest.approx(ref_rew[a], rel=1e-6)
                assert "num_steps" in info["episode_metrics"]
                assert_obs_equal(slot(obs, i), with_state(refs[0], fresh[a]))  # the returned obs is the reset one
            np.testing.assert_array_equal(infos[0]["terminal_observation"]["state"], infos[2]["terminal_observation"]["state"])
            for i in range(3, 6):
                assert "terminal_observation" not in infos[i] and "episode" not in infos[i]
                assert not infos[i]["TimeLimit.truncated"]
        assert_in_space(venv, obs)
        assert venv.reset_infos[0] and "step_metrics" in venv.reset_infos[0]
        # the next episode of copy 0 starts at step 0 again
        for _ in range(2):
            _, _, done, _ = venv.step(flat(6))
        _, _, done, infos = venv.step(flat(6))
        np.testing.assert_array_equal(done, [True] * 3 + [False] * 3)
        assert infos[0]["episode"]["l"] == 3
    finally:
        venv.close()
        for r in refs:
            r.close()


def test_midepisode_termination_makes_an_absorbing_slot():
    seed = 4
    venv = PettingZooVecEnv([obstacle_factory(seed)])
    try:
        venv.seed(seed)
        venv.reset()
        assert len(venv.get_attr("world")[0].obstacles) == 1
        actions = flat(3, prim=7.0)
        actions[:, 4] = 0.8  # straight ahead, speeding up to 6 m/s (terminal velocity): uav_0 flies into the cylinder
        dead_at, ret0 = None, 0.0
        for t in range(1, 7):
            obs, rew, done, infos = venv.step(actions)
            assert_in_space(venv, obs)
            if dead_at is None:
                ret0 += rew[0]
            if dead_at is None and done[0]:
                dead_at = t
                assert t < 6, "uav_0 must hit the cylinder before the time limit"
                assert not done[1:].any(), "only the crashed UAV is done"
                info = infos[0]
                assert info["active"] is True and info["TimeLimit.truncated"] is False
                assert info["crashed"] or info["collision"]
                assert info["terminal_observation"]["mask"][0] == 1.0
                assert set(info["terminal_observation"]) == set(venv.observation_space.spaces)
                assert info["episode"]["l"] == t and info["episode"]["r"] == pytest.approx(ret0, rel=1e-5, abs=1e-3)
                assert all(np.all(v == 0) for v in slot(obs, 0).values())  # absorbing from now on
                actions = actions.copy()
                actions[0] = np.nan  # ignored: never sent to the env (which would reject it)
            elif dead_at is not None and t < 6:
                assert done[0] and not done[1:].any()
                assert rew[0] == 0.0 and np.all(rew[1:] != 0.0)
                assert infos[0]["active"] is False and all(i["active"] for i in infos[1:])
                assert "episode" not in infos[0] and "terminal_observation" not in infos[0]
                assert not infos[0]["TimeLimit.truncated"]
                for k, v in slot(obs, 0).items():
                    assert np.all(v == 0), k  # zero observation, "state" included
                assert slot(obs, 1)["mask"][0] == 1.0 and slot(obs, 1)["mask"].sum() == 2.0  # uav_0 left the graph
            elif t == 6:  # truncation ends the copy
                assert done.all()
                assert infos[0]["TimeLimit.truncated"] is False and infos[0]["active"] is False
                assert all(np.all(v == 0) for v in infos[0]["terminal_observation"].values())
                assert all(i["TimeLimit.truncated"] and i["episode"]["l"] == 6 for i in infos[1:])
                assert "episode" not in infos[0]
                assert all("episode_metrics" in i for i in infos)
                assert slot(obs, 0)["mask"][0] == 1.0  # reset: uav_0 is back
        assert dead_at is not None
        obs, rew, done, infos = venv.step(flat(3))  # the new episode: every slot active again
        assert all(i["active"] for i in infos) and not done.any()
    finally:
        venv.close()


# ---------------------------------------------------------------------------------------------- seeding


def rollout(venv, seed, steps=30):
    rng = np.random.default_rng(123)
    venv.seed(seed)
    out = [venv.reset()]
    rews, dones = [], []
    for _ in range(steps):
        actions = np.concatenate([rng.uniform(-2, 16, (venv.num_envs, 1)), rng.uniform(-1.5, 1.5, (venv.num_envs, 9))], axis=1)
        obs, rew, done, infos = venv.step(actions.astype(np.float32))
        out.append(obs)
        rews.append(rew)
        dones.append(done)
    return out, np.array(rews), np.array(dones)


SEEDED = dict(num_uavs=2, num_obstacles=8, max_steps=7)


def test_same_seed_same_rollout_and_different_seeds_differ():
    runs = {}
    for name, seed in (("a", 5), ("b", 5), ("c", 6), ("z1", 0), ("z2", 0)):
        venv = PettingZooVecEnv([factory(**SEEDED), factory(**SEEDED)])
        try:
            runs[name] = rollout(venv, seed)
        finally:
            venv.close()
    (oa, ra, da), (ob, rb, db), (oc, rc, _) = runs["a"], runs["b"], runs["c"]
    assert da.sum() > 0  # episodes ended and copies auto-reset within the rollout
    for x, y in zip(oa, ob):
        assert_obs_equal(x, y)
    np.testing.assert_array_equal(ra, rb)
    np.testing.assert_array_equal(da, db)
    assert not np.array_equal(ra, rc)
    assert not np.array_equal(oa[0]["self"], oc[0]["self"])
    assert not np.array_equal(oa[0]["state"][0], oa[0]["state"][2])  # copies get seed + copy_index
    for x, y in zip(runs["z1"][0], runs["z2"][0]):  # seed 0 is a seed
        assert_obs_equal(x, y)


def test_seeds_are_used_once():
    venv = make_formation_vec_env(2, seed=9, **SEEDED)
    try:
        first, second = venv.reset(), venv.reset()
        assert not np.array_equal(first["self"], second["self"])  # the second reset continues the streams
        venv.seed(9)
        assert_obs_equal(venv.reset(), first)
    finally:
        venv.close()


# ---------------------------------------------------------------------------------------------- subprocess


def test_subprocess_matches_in_process():
    fns = [factory(**SEEDED), factory(**SEEDED)]
    local = PettingZooVecEnv(fns)
    remote = PettingZooVecEnv(fns, subprocess=True)
    try:
        assert remote.observation_space == local.observation_space and remote.action_space == local.action_space
        (ol, rl, dl), (orem, rrem, drem) = rollout(local, 2, steps=20), rollout(remote, 2, steps=20)
        for x, y in zip(ol, orem):
            assert_obs_equal(x, y)
        np.testing.assert_array_equal(rl, rrem)
        np.testing.assert_array_equal(dl, drem)
        assert remote.get_attr("max_steps") == [7] * 4
        remote.set_attr("max_steps", 3, indices=[3])
        assert remote.get_attr("max_steps") == [7, 7, 3, 3]
        state = remote.env_method("state", indices=[1])
        assert len(state) == 1 and state[0].shape == remote.observation_space["state"].shape
        assert remote.env_is_wrapped(FormationTrackingEnv) == [True] * 4
        with pytest.raises(AttributeError):
            remote.get_attr("no_such_attribute")
        bad = flat(4)
        bad[2, 0] = np.inf
        with pytest.raises(ValueError, match="NaN or inf"):  # raised in the worker, re-raised here
            remote.step(bad)
        remote.step(flat(4))  # the pipes stay in sync
    finally:
        remote.close()
        local.close()
    remote.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        remote.get_attr("max_steps")


def test_attribute_access_in_process():
    from stable_baselines3.common.monitor import Monitor

    venv = PettingZooVecEnv([factory(), factory(max_steps=9)])
    try:
        assert venv.get_attr("max_steps") == [6, 6, 6, 9, 9, 9]
        assert venv.get_attr("max_steps", indices=[4]) == [9]
        venv.set_attr("max_steps", 2, indices=[0, 1])
        assert venv.get_attr("max_steps") == [2, 2, 2, 9, 9, 9]
        calls = []
        venv._runners[0].env.ping = lambda x=1: calls.append(x) or len(calls)
        assert venv.env_method("ping", 5, indices=[0, 1, 2]) == [1, 1, 1]  # once per copy
        assert calls == [5]
        assert venv.env_is_wrapped(Monitor) == [False] * 6
        assert venv.has_attr("num_uavs") and not venv.has_attr("no_such_attribute")
    finally:
        venv.close()
    venv.close()


def test_render_rgb_array():
    venv = PettingZooVecEnv([factory(num_uavs=2, render_mode="rgb_array", render_size=(64, 48))] * 2)
    try:
        venv.reset()
        frame = venv.render()
        assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8
        images = venv.get_images()
        assert len(images) == 4 and images[0].shape == (48, 64, 3)
    finally:
        venv.close()


# ---------------------------------------------------------------------------------------------- SB3


def test_ppo_multiinput_learns_with_seed():
    torch = pytest.importorskip("torch")
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    params = []
    for _ in range(2):
        venv = PettingZooVecEnv([factory(num_uavs=2, max_steps=4)])
        model = PPO("MultiInputPolicy", venv, n_steps=8, batch_size=8, n_epochs=2, seed=0, device="cpu",
                    policy_kwargs=dict(net_arch=[16]))
        model.learn(total_timesteps=2 * 8 * venv.num_envs)
        assert model.num_timesteps == 32
        assert len(model.ep_info_buffer) > 0 and {"r", "l", "t"} <= set(model.ep_info_buffer[0])
        params.append(torch.nn.utils.parameters_to_vector(model.policy.parameters()).detach().clone())
        venv.close()
    assert torch.equal(params[0], params[1])  # PPO(seed=0) seeds the vec env too: identical training
