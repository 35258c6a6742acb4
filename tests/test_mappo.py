"""MAPPO on the graph policy: log-prob consistency, ValueNorm, save/load, variable N, learning."""

import numpy as np
import pytest
import torch

from gym_uav_formation.envs import FormationTrackingEnv
from policies.controllers import FlyAtTargetController, PolicyController, RandomController, load_policy
from policies.mappo import MAPPO
from policies.value_norm import ValueNorm
from policies.vec_env import make_formation_vec_env

torch.set_num_threads(1)
EASY = dict(scenario="paper-low", num_uavs=3, obstacles="none", dynamics="kinematic", sensing=None, max_steps=16)
SMALL = dict(policy_kwargs=dict(features_extractor_kwargs=dict(use_voxels=False)), n_steps=32, batch_size=96, n_epochs=4)


def episode_return(controller, seeds=(100, 101, 102), **env_kw) -> float:
    total = []
    for seed in seeds:
        env = FormationTrackingEnv(**{**EASY, **env_kw})
        obs, _ = env.reset(seed=seed)
        ret = 0.0
        while env.agents:
            obs, rew, *_ = env.step(controller.act({a: obs[a] for a in env.agents}))
            ret += float(np.mean(list(rew.values())))
        total.append(ret)
        env.close()
    return float(np.mean(total))


def test_value_norm_round_trip_and_statistics():
    vn = ValueNorm(beta=0.9)
    data = torch.randn(4000) * 7.0 + 3.0
    for chunk in data.split(100):
        vn.update(chunk)
    mean, std = vn.stats()
    assert float(mean) == pytest.approx(3.0, abs=0.6) and float(std) == pytest.approx(7.0, rel=0.15)
    x = torch.linspace(-5, 5, 11)
    torch.testing.assert_close(vn.denormalize(vn.normalize(x)), x)


def test_first_epoch_ratios_are_one_with_voxels():
    venv = make_formation_vec_env(1, seed=0, **{**EASY, "sensing": "analytic", "obstacles": "low"})
    model = MAPPO(venv, n_steps=16, batch_size=24, n_epochs=1, seed=0)
    model.learn(96)
    assert model.initial_ratio_deviation < 1e-5
    venv.close()


def test_save_load_predict_and_variable_n(tmp_path):
    venv = make_formation_vec_env(1, seed=0, **EASY)
    model = MAPPO(venv, seed=0, **SMALL)
    model.learn(96)
    model.save(tmp_path / "m.zip")
    a, b = PolicyController(model.policy), load_policy(tmp_path / "m.zip")
    for n in (3, 6, 12):  # trained with 3 UAVs, the same weights fly any N up to max_agents
        env = FormationTrackingEnv(**{**EASY, "num_uavs": n})
        obs, _ = env.reset(seed=0)
        act_a, act_b = a.act(obs), b.act(obs)
        assert set(act_a) == set(env.agents)
        for ag in act_a:
            assert act_a[ag]["primitive"] == act_b[ag]["primitive"]
            np.testing.assert_array_equal(act_a[ag]["refine"], act_b[ag]["refine"])
        env.step(act_a)  # real env accepts them
        env.close()
    # SB3's own predict on the vec env observation agrees with the controller
    obs = venv.reset()
    flat, _ = model.predict(obs, deterministic=True)
    assert flat.shape == (3, 10)
    venv.close()


def test_short_training_improves_the_return():
    # Untrained, the policy's mean refinement asks for no terminal speed: under the mean-speed timing
    # it hovers and loses the 1 m/s target (about -356, nearly all tracking cost). 6000 steps learn to
    # follow it. With the default crash_penalty (50 per decision left) these few steps first learn
    # speed, then crash (looping terminal velocities) before they learn caution, so this test of the
    # learning machinery runs with a crash cost of 5 per decision left.
    learn = dict(EASY, crash_penalty=5.0)
    untrained_model = MAPPO(make_formation_vec_env(1, seed=0, **learn), seed=0, **SMALL)
    before = episode_return(PolicyController(untrained_model.policy), crash_penalty=5.0)
    venv = make_formation_vec_env(1, seed=0, **learn)
    model = MAPPO(venv, seed=0, **SMALL)
    model.learn(6000)
    after = episode_return(PolicyController(model.policy), crash_penalty=5.0)
    venv.close()
    assert after > before + 0.5 * abs(before), (before, after)  # measured: -356 -> -72


def test_reference_controllers_follow_the_protocol():
    env = FormationTrackingEnv(**EASY)
    obs, _ = env.reset(seed=0)
    for c in (RandomController(0), FlyAtTargetController()):
        c.reset({})
        acts = c.act(obs)
        assert set(acts) == set(obs)
        env.step(acts)
    env.close()


def test_exported_actor_matches_eager(tmp_path):
    from policies.export import DeterministicActor, export_torchscript

    venv = make_formation_vec_env(1, seed=0, **{**EASY, "sensing": "analytic"})
    model = MAPPO(venv, seed=0, n_steps=16, batch_size=48, n_epochs=1)
    venv.close()
    export_torchscript(model.policy, tmp_path / "actor.pt")
    loaded = torch.jit.load(str(tmp_path / "actor.pt"))
    env = FormationTrackingEnv(**{**EASY, "sensing": "analytic", "obstacles": "high", "num_uavs": 5})
    obs, _ = env.reset(seed=3)
    agents = list(obs)
    inputs = [torch.as_tensor(np.stack([obs[a][k] for a in agents])) for k in ("self", "voxels", "nodes", "edges", "mask")]
    with torch.no_grad():
        k_e, r_e = DeterministicActor(model.policy).eval()(*inputs)
        k_t, r_t = loaded(*inputs)
    torch.testing.assert_close(k_t, k_e)
    torch.testing.assert_close(r_t, r_e, rtol=1e-5, atol=1e-6)
    # and it is the controller's deterministic action
    acts = PolicyController(model.policy).act(obs)
    assert [acts[a]["primitive"] for a in agents] == k_e.tolist()
    np.testing.assert_allclose(np.stack([acts[a]["refine"] for a in agents]), np.clip(r_e.numpy(), -1, 1), rtol=1e-5, atol=1e-6)
    env.close()


def test_load_pretrained_names_the_missing_file(monkeypatch, tmp_path):
    import policies.controllers as controllers

    monkeypatch.setattr(controllers, "PRETRAINED", tmp_path / "missing.zip")
    with pytest.raises(FileNotFoundError, match="missing.zip"):
        controllers.load_pretrained()


def test_shipped_policy_runs_the_demo(tmp_path):
    from gym_uav_formation.policy_demo import pretrained_available, run_policy_demo

    assert pretrained_available()
    metrics = run_policy_demo(out=str(tmp_path), max_steps=3, verbose=False)
    assert metrics["duration_s"] == pytest.approx(1.5)
    assert (tmp_path / "policy_episode.mp4").stat().st_size > 0 and (tmp_path / "policy_episode_topdown.png").is_file()


def test_shielded_policy_picks_its_most_likely_safe_primitive():
    """On real observations in a dense field, the shielded choice is the argmax of the policy's
    logits over the primitives that primitive_clearance calls safe (an independent recomputation)."""
    from gym_uav_formation.shield import primitive_clearance

    env_kw = {**EASY, "obstacles": "high", "sensing": "analytic", "num_uavs": 6}
    venv = make_formation_vec_env(1, seed=0, **env_kw)
    model = MAPPO(venv, seed=0, n_steps=16, batch_size=24)
    venv.close()
    ctrl = PolicyController(model.policy, shield=True)
    env = FormationTrackingEnv(**env_kw)
    obs, _ = env.reset(seed=3)
    checked = 0
    for _ in range(4):
        acts = ctrl.act(obs)
        batch = {k: torch.as_tensor(np.stack([obs[a][k] for a in obs]), dtype=torch.float32) for k in ctrl.keys}
        with torch.no_grad():
            latent = model.policy.mlp_extractor.policy_net(model.policy.features_extractor.actor_features(batch))
            dist = model.policy._get_action_dist_from_latent(latent)
            logits = dist.distribution.logits.numpy()
            means = torch.stack([dist.refine_mean(torch.full((len(obs),), k)) for k in range(15)], 1).clamp(-1, 1).numpy()
        clear = primitive_clearance(batch["self"][:, :3].numpy(), batch["voxels"].numpy(), np.arange(15), means)
        for i, a in enumerate(obs):
            safe = clear[i] > 0
            if safe.any():
                want = int(np.flatnonzero(safe)[np.argmax(logits[i][safe])])
                assert acts[a]["primitive"] == want
                np.testing.assert_allclose(acts[a]["refine"], means[i, want], atol=1e-5)
                checked += 1
        obs, *_ = env.step(acts)
        obs = {a: obs[a] for a in env.agents}
    env.close()
    assert checked >= 12


def test_shipped_policy_beats_fly_at_target_on_collisions_and_keeps_the_target():
    """The shipped checkpoint (with its shield, as the `mappo` controller deploys it), validation seed,
    kinematic paper-medium: it touches far less than fly-at-target, whose UAVs all pile onto the target,
    and it tracks the target."""
    from gym_uav_formation.controllers import make_controller

    def run(spec):
        env = FormationTrackingEnv("paper-medium", dynamics="kinematic", max_steps=40)
        obs, _ = env.reset(seed=105)
        ctrl = make_controller(spec)
        ctrl.reset({"env": env, "num_uavs": env.num_uavs, "agents": list(env.agents), "seed": 105})
        while env.agents:
            obs, *_ = env.step(ctrl.act({a: obs[a] for a in env.agents}))
        m = env.episode_metrics()
        env.close()
        return m

    ours, naive = run("mappo"), run("fly-at-target")
    assert naive["collision_rate_pct"] > 10.0  # the reference does collide here
    assert ours["collision_rate_pct"] < 0.1 * naive["collision_rate_pct"], (ours, naive)
    assert ours["tracking_error_m"] < 1.0 and ours["path_ratio"] < 1.4 and ours["alive_pct"] == 100.0, ours
