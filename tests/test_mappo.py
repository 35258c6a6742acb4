"""MAPPO on the graph policy: log-prob consistency, ValueNorm, save/load, variable N, learning."""

import dataclasses
import types
import warnings

import numpy as np
import pytest
import torch

from gym_uav_formation.envs import FormationTrackingEnv
from policies.controllers import FlyAtTargetController, PolicyController, RandomController, load_policy
from policies.mappo import MAPPO
from policies.policy import GraphMAPPOPolicy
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


def test_value_norm_restart_is_a_fresh_normalizer_and_keeps_the_heads_denormalized_outputs():
    torch.manual_seed(0)
    vn = ValueNorm()
    for _ in range(50):  # a long history of returns unlike the new ones
        vn.update(torch.randn(500) * 158.0 - 70.0)
    head = torch.nn.Linear(8, 1)
    h = torch.randn(32, 8)
    with torch.no_grad():
        before = vn.denormalize(head(h))
    new = torch.randn(3000) * 8.0 - 65.0
    vn.restart(new, head=head)
    fresh = ValueNorm()
    fresh.update(new)
    torch.testing.assert_close(torch.stack(vn.stats()), torch.stack(fresh.stats()))
    mean, std = vn.stats()
    assert float(mean) == pytest.approx(float(new.mean()), rel=1e-5)
    assert float(std) == pytest.approx(float(new.std(unbiased=False)), rel=1e-4)
    with torch.no_grad():
        torch.testing.assert_close(vn.denormalize(head(h)), before, rtol=1e-5, atol=1e-3)
    vn.restart(new)  # without a head only the statistics change
    torch.testing.assert_close(torch.stack(vn.stats()), torch.stack(fresh.stats()))


@pytest.mark.parametrize("restart", ["", "keep-values", "keep-weights"])
def test_mappo_value_norm_restart_fires_once_on_the_first_update(tmp_path, restart):
    venv = make_formation_vec_env(1, seed=0, **EASY)
    model = MAPPO(venv, n_steps=16, batch_size=24, n_epochs=1, seed=0, value_norm_restart=restart)
    norm = model.policy.value_normalizer
    for _ in range(20):
        norm.update(torch.full((10,), 500.0))  # stale statistics, far from this env's returns
    model.learn(16)
    mean, std = (float(v) for v in norm.stats())
    returns = model.rollout_buffer.returns * std + mean  # the update normalized them with these statistics
    if restart:
        assert mean == pytest.approx(float(returns.mean()), rel=1e-4, abs=1e-4) and model.value_norm_restart == ""
        assert std == pytest.approx(float(returns.std()), rel=1e-3)
    else:
        assert mean > 400.0  # the history dominates
    model.save(tmp_path / "m.zip")
    loaded = MAPPO.load(tmp_path / "m.zip", env=venv, device="cpu")
    assert loaded.value_norm_restart == ""
    venv.close()
    with pytest.raises(ValueError, match="value_norm_restart"):
        MAPPO(venv, n_steps=16, batch_size=24, value_norm_restart="yes")


def test_first_epoch_ratios_are_one_with_voxels():
    venv = make_formation_vec_env(1, seed=0, **{**EASY, "sensing": "analytic", "obstacles": "low"})
    model = MAPPO(venv, n_steps=16, batch_size=24, n_epochs=1, seed=0)
    model.learn(96)
    assert model.initial_ratio_deviation < 1e-5
    venv.close()


def test_masked_rollouts_and_updates_keep_ratio_one_and_never_pick_a_masked_primitive():
    env_kw = {**EASY, "sensing": "analytic", "obstacles": "high", "num_uavs": 4, "max_steps": 24}
    venv = make_formation_vec_env(1, seed=0, **env_kw)
    model = MAPPO(venv, n_steps=24, batch_size=32, n_epochs=1, seed=0)
    assert model.policy.masked
    model.learn(96)
    assert model.initial_ratio_deviation < 1e-5  # with the mask in the stored log-probs and in evaluate_actions
    buf = model.rollout_buffer
    mask = buf.observations["primitive_mask"].reshape(-1, 15) > 0.5
    k = np.rint(buf.actions[..., 0].reshape(-1)).astype(int)
    live = mask.any(axis=1)  # absorbing slots carry an all-zero mask
    assert (~mask[live]).sum() > 0  # the field closes some primitives
    assert mask[live, k[live]].all()
    # the deployed controller applies the same mask, computed from the observation when the entry is absent
    env = FormationTrackingEnv(**env_kw)
    obs, _ = env.reset(seed=101)
    ctrl = PolicyController(model.policy)
    ctrl.reset({"env": env})
    with_key = ctrl.act(obs)
    without = ctrl.act({a: {k: v for k, v in o.items() if k != "primitive_mask"} for a, o in obs.items()})
    assert with_key.keys() == without.keys()
    for a in obs:
        assert with_key[a]["primitive"] == without[a]["primitive"] and obs[a]["primitive_mask"][with_key[a]["primitive"]] == 1
    env.close()
    venv.close()


def test_critic_warmup_trains_the_critic_alone_and_actor_lr_scale_survives_a_reload(tmp_path):
    venv = make_formation_vec_env(1, seed=0, **EASY)
    model = MAPPO(venv, n_steps=16, batch_size=24, n_epochs=2, seed=0, critic_warmup=10_000, actor_lr_scale=0.1,
                  learning_rate=1e-3)
    groups = model.policy.optimizer.param_groups
    critic = {id(p) for p in model.critic_parameters()}
    assert [g["lr_scale"] for g in groups] == [1.0, 0.1] and {id(p) for p in groups[0]["params"]} == critic
    before = {n: p.detach().clone() for n, p in model.policy.named_parameters()}
    model.learn(96)
    assert [g["lr"] for g in model.policy.optimizer.param_groups] == pytest.approx([1e-3, 1e-4])
    changed = {n for n, p in model.policy.named_parameters() if not torch.equal(p, before[n])}
    named = dict(model.policy.named_parameters())
    assert changed and all(id(named[n]) in critic for n in changed)  # only the critic moved during the warm-up
    assert all(p.requires_grad for p in model.policy.parameters())  # and the actor is trainable again after it
    model.save(tmp_path / "m.zip")
    loaded = MAPPO.load(tmp_path / "m.zip", env=venv, device="cpu")
    assert [g["lr_scale"] for g in loaded.policy.optimizer.param_groups] == [1.0, 0.1]
    loaded.critic_warmup = 0
    loaded.learn(48, reset_num_timesteps=False)
    critic_names = {n for n, p in named.items() if id(p) in critic}
    assert any(not torch.equal(p, before[n]) for n, p in loaded.policy.named_parameters() if n not in critic_names)
    venv.close()


def test_critic_detach_keeps_the_value_loss_out_of_the_observation_encoders():
    venv = make_formation_vec_env(1, seed=0, **EASY)
    obs = venv.reset()
    for detach in (False, True):
        model = MAPPO(venv, n_steps=16, batch_size=24, seed=0, policy_kwargs={"critic_detach": detach})
        batch, _ = model.policy.obs_to_tensor(obs)
        model.policy.predict_values(batch).sum().backward()
        fe_grads = [p.grad for p in model.policy.features_extractor.self_net.parameters()]
        reached = any(g is not None and bool(g.abs().sum() > 0) for g in fe_grads)
        assert reached is (not detach)
        assert all(p.grad is not None for p in model.policy.value_net.parameters())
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
    keys = ("self", "voxels", "nodes", "edges", "mask", "primitive_mask")
    inputs = [torch.as_tensor(np.stack([obs[a][k] for a in agents])) for k in keys]
    with torch.no_grad():
        k_e, r_e = DeterministicActor(model.policy).eval()(*inputs)
        k_t, r_t = loaded(*inputs)
        # a mask that forbids each row's unmasked choice: both must move to an allowed primitive
        free = torch.ones(len(agents), 15)
        k_free, _ = DeterministicActor(model.policy).eval()(*inputs[:-1], free)
        forbid = free.clone()
        forbid[torch.arange(len(agents)), k_free] = 0
        k_fe, r_fe = DeterministicActor(model.policy).eval()(*inputs[:-1], forbid)
        k_ft, r_ft = loaded(*inputs[:-1], forbid)
    torch.testing.assert_close(k_t, k_e)
    torch.testing.assert_close(r_t, r_e, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(k_ft, k_fe)
    torch.testing.assert_close(r_ft, r_fe, rtol=1e-5, atol=1e-6)
    assert bool((k_fe != k_free).all()) and bool(forbid[torch.arange(len(agents)), k_fe].all())
    # and it is the controller's deterministic action, eager or through its own traced actor
    acts = PolicyController(model.policy).act(obs)
    scripted = PolicyController(model.policy, torchscript=True)
    lost = {a: {**obs[a], "mask": np.r_[obs[a]["mask"][:2], np.zeros(14, obs[a]["mask"].dtype)]} for a in agents[:2]}
    # traced on 5 agents, run on 3, then on 2 that see one neighbour (fewer graph rows: a second trace)
    for frame in (obs, {a: obs[a] for a in agents[:3]}, lost):
        got, want = scripted.act(frame), PolicyController(model.policy).act(frame)
        assert [got[a]["primitive"] for a in frame] == [want[a]["primitive"] for a in frame]
        np.testing.assert_allclose(np.stack([got[a]["refine"] for a in frame]), np.stack([want[a]["refine"] for a in frame]),
                                   atol=1e-5)
    assert sorted(scripted._script) == [2, 5]
    with pytest.raises(ValueError, match="deterministic"):
        PolicyController(model.policy, torchscript=True, shield=True)
    assert [acts[a]["primitive"] for a in agents] == k_e.tolist()
    np.testing.assert_allclose(np.stack([acts[a]["refine"] for a in agents]), np.clip(r_e.numpy(), -1, 1), rtol=1e-5, atol=1e-6)
    env.close()


def test_load_pretrained_names_the_missing_file(monkeypatch, tmp_path):
    import policies.controllers as controllers

    monkeypatch.setattr(controllers, "PRETRAINED", tmp_path / "missing.zip")
    with pytest.raises(FileNotFoundError, match="missing.zip"):
        controllers.load_pretrained()


def test_shipped_policy_runs_the_demo(tmp_path):
    from policies.demo import pretrained_available, run_policy_demo

    assert pretrained_available()
    metrics = run_policy_demo(out=str(tmp_path), max_steps=3, verbose=False)
    assert metrics["duration_s"] == pytest.approx(1.5)
    assert (tmp_path / "policy_episode.mp4").stat().st_size > 0 and (tmp_path / "policy_episode_topdown.png").is_file()


def test_shipped_controllers_are_the_network_with_its_mask_and_the_bare_network():
    """`mappo` is what ships: the recorded mask with its brake, the recorded guidance settings and no shield;
    `mappo-bare` is the same weights with no mask and no brake; the old `mappo-unshielded` name still builds `mappo`, with a DeprecationWarning."""
    from gym_uav_formation.controllers import make_controller
    from policies.controllers import PRETRAINED

    shipped, bare = make_controller("mappo"), make_controller("mappo-bare")
    assert shipped.primitive_mask and shipped.brake and not shipped.shield
    assert shipped.mask_config == MAPPO.load(str(PRETRAINED), device="cpu").policy.mask_config
    assert not bare.primitive_mask and not bare.brake and not bare.shield
    assert dataclasses.replace(bare.mask_config, fallback_brake=True) == shipped.mask_config
    # both fly the guidance gradient the checkpoint records (a size cue, policies/pretrained/README.md)
    recorded = MAPPO.load(str(PRETRAINED), device="cpu").policy
    assert recorded.guidance_size_weight > 0
    assert shipped.env_kwargs == bare.env_kwargs == {"guidance_size_weight": recorded.guidance_size_weight,
                                                      "guidance_size_scale": recorded.guidance_size_scale}
    for a, b in zip(shipped.policy.state_dict().values(), bare.policy.state_dict().values()):
        assert torch.equal(a, b)  # the same weights
    with pytest.warns(DeprecationWarning, match="mappo-bare"):
        old = make_controller("mappo-unshielded")
    assert old.primitive_mask and old.brake and not old.shield
    assert make_controller("mappo+shield").shield


def test_shielded_policy_picks_its_most_likely_safe_primitive():
    """On real observations in a dense field, the shielded choice is the argmax of the policy's
    logits over the primitives that primitive_clearance calls safe (an independent recomputation)."""
    from gym_uav_formation.shield import primitive_clearance

    env_kw = {**EASY, "obstacles": "high", "sensing": "analytic", "num_uavs": 6}
    venv = make_formation_vec_env(1, seed=0, **env_kw)
    model = MAPPO(venv, seed=0, n_steps=16, batch_size=24)
    venv.close()
    ctrl = PolicyController(model.policy, shield=True, primitive_mask=False)  # the shield alone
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
    """The shipped controller (the network with its recorded mask and brake, no shield, as `mappo` deploys it),
    validation seed, kinematic paper-medium: it touches far less than fly-at-target, whose UAVs all pile onto
    the target, and it tracks the target."""
    from gym_uav_formation.controllers import controller_env_kwargs, make_controller

    def run(spec):
        ctrl = make_controller(spec)
        env = FormationTrackingEnv("paper-medium", dynamics="kinematic", max_steps=40, **controller_env_kwargs(ctrl))
        obs, _ = env.reset(seed=105)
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


def test_checkpoints_record_the_training_mask_and_deployment_computes_it(tmp_path):
    from gym_uav_formation.action_mask import MaskConfig, observations_mask
    from policies.policy import as_mask_config

    long = MaskConfig(horizon=2.0, margin=1.5)  # wide enough to differ from the default at the start
    env_kw = {**EASY, "sensing": "analytic", "obstacles": "high", "num_uavs": 6, "max_steps": 8}
    venv = make_formation_vec_env(1, seed=0, **env_kw, mask_config=long)
    model = MAPPO(venv, n_steps=8, batch_size=24, n_epochs=1, seed=0)
    assert model.policy.mask_config == long  # taken from the training env
    model.save(tmp_path / "m.zip")
    venv.close()
    ctrl = load_policy(tmp_path / "m.zip")
    assert ctrl.mask_config == long  # travels with the checkpoint, no env needed

    env = FormationTrackingEnv(**env_kw)  # the default (1 s) mask in its observations
    obs, _ = env.reset(seed=104)
    agents = list(obs)
    want = observations_mask([obs[a] for a in agents], **{**env.mask_kwargs, "config": long})
    env_rows = np.stack([obs[a]["primitive_mask"] for a in agents])
    assert (want != env_rows).any()  # the two look-aheads disagree here, so the check below can fail
    ctrl.reset({"env": env})
    batch = {k: torch.as_tensor(np.stack([obs[a][k] for a in agents]), dtype=torch.float32) for k in ctrl.keys}
    np.testing.assert_array_equal(ctrl._masks(obs, agents, batch).numpy(), want)
    for a, k in ctrl.act(obs).items():
        assert want[agents.index(a), k["primitive"]] == 1
    # told to use the env's config, it reads the env's entry (a sentinel here) instead of recomputing
    same = load_policy(tmp_path / "m.zip", mask_config=MaskConfig())
    same.reset({"env": env})
    sentinel = {a: {**o, "primitive_mask": np.eye(15, dtype=np.int8)[3]} for a, o in obs.items()}
    assert {k["primitive"] for k in same.act(sentinel).values()} == {3}
    env.close()

    # a resume onto another env records that env's mask: the policy trains, and deploys, with it
    venv = make_formation_vec_env(1, seed=0, **env_kw)
    assert MAPPO.load(tmp_path / "m.zip", env=venv, device="cpu").policy.mask_config == MaskConfig()
    venv.close()
    assert as_mask_config({"horizon": 2.0, "margin": 1.5}) == long
    with pytest.raises(TypeError, match="mask_config"):
        as_mask_config(2.0)
    with pytest.raises(TypeError, match="mask_config"):
        load_policy(tmp_path / "m.zip", mask_config={"horizon": 2.0})


def test_the_shipped_size_cue_draws_the_4_uav_square_in():
    """The shipped N = 6 weights at N = 4 (validation seed, kinematic paper-medium): without the cue the square
    spreads to several times the template's RMS radius; with the cue the checkpoint records, it holds much
    nearer the size asked for (guidance_size_scale x the template's)."""
    from gym_uav_formation.controllers import controller_env_kwargs, make_controller
    from gym_uav_formation.formation import rms_radius

    def size_ratio(env_kw):
        ctrl = make_controller("mappo")
        env = FormationTrackingEnv("paper-medium", num_uavs=4, dynamics="kinematic", max_steps=80, **env_kw)
        obs, _ = env.reset(seed=105)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # the first run flies without the cue on purpose
            ctrl.reset({"env": env})
        radii = []
        while env.agents:
            obs, *_ = env.step(ctrl.act({a: obs[a] for a in env.agents}))
            radii.append(float(rms_radius(env.world.state.pos[env.alive])))
        ratio = float(np.mean(radii[-20:])) / float(rms_radius(env.schedule.template_at(0.0)))
        alive = int(env.alive.sum())
        env.close()
        return ratio, alive

    cue = controller_env_kwargs(make_controller("mappo"))
    assert cue["guidance_size_weight"] > 0
    plain, alive_plain = size_ratio({"guidance_size_weight": 0.0})
    cued, alive_cued = size_ratio(cue)
    assert alive_plain == alive_cued == 4
    assert plain > 4.0, plain  # the spread square of Table III's old N = 4 miss
    assert cued < 0.65 * plain and abs(cued - cue["guidance_size_scale"]) < abs(plain - cue["guidance_size_scale"]) / 2, (cued, plain)


def test_checkpoints_record_the_guidance_size_weight_and_the_harness_flies_with_it(tmp_path):
    from gym_uav_formation.controllers import controller_env_kwargs
    from gym_uav_formation.harness.evaluate import EvalConfig, run_episode_job

    env_kw = {**EASY, "num_uavs": 3, "max_steps": 4}
    venv = make_formation_vec_env(1, seed=0, **env_kw, guidance_size_weight=0.25, guidance_size_scale=1.5)
    model = MAPPO(venv, n_steps=8, batch_size=24, n_epochs=1, seed=0)
    assert (model.policy.guidance_size_weight, model.policy.guidance_size_scale) == (0.25, 1.5)  # from the training env
    model.save(tmp_path / "g.zip")
    venv.close()
    ctrl = load_policy(tmp_path / "g.zip")
    assert ctrl.env_kwargs == {"guidance_size_weight": 0.25, "guidance_size_scale": 1.5} == controller_env_kwargs(ctrl)

    plain = FormationTrackingEnv(**env_kw)
    plain.reset(seed=1)
    with pytest.warns(RuntimeWarning, match="guidance_size_weight': 0.25"):
        ctrl.reset({"env": plain})  # the observation differs, and the controller cannot mend it: it says so
    plain.close()
    sized = FormationTrackingEnv(**env_kw, **ctrl.env_kwargs)
    sized.reset(seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ctrl.reset({"env": sized})
    sized.close()

    # the harness builds the env with the controller's keywords (the caller's own win)
    cfg = EvalConfig(scenario=EASY["scenario"], controller=str(tmp_path / "g.zip"), seeds=[2], num_uavs=3,
                     dynamics=EASY["dynamics"], max_steps=2, workers=1,
                     env_kwargs={k: v for k, v in env_kw.items() if k not in ("scenario", "num_uavs", "dynamics", "max_steps")})
    seen = []
    orig = FormationTrackingEnv.formation_gradient
    try:
        FormationTrackingEnv.formation_gradient = lambda self: (seen.append((self.guidance_size_weight,
                                                                             self.guidance_size_scale)), orig(self))[1]
        result = run_episode_job(cfg, 2)
        assert seen and set(seen) == {(0.25, 1.5)}
        assert result["env_kwargs"] == {**cfg.env_kwargs, "guidance_size_weight": 0.25, "guidance_size_scale": 1.5}
        seen.clear()
        with pytest.warns(RuntimeWarning, match="guidance_size_weight"):  # told otherwise: it flies as told, and warns
            run_episode_job(dataclasses.replace(cfg, env_kwargs={**cfg.env_kwargs, "guidance_size_weight": 0.0}), 2)
        assert seen and set(seen) == {(0.0, 1.5)}
    finally:
        FormationTrackingEnv.formation_gradient = orig
    with pytest.raises(ValueError, match="guidance_size_weight"):
        GraphMAPPOPolicy(model.observation_space, model.action_space, lambda _: 1e-4, guidance_size_weight=-1.0)
    with pytest.raises(ValueError, match="guidance_size_scale"):
        GraphMAPPOPolicy(model.observation_space, model.action_space, lambda _: 1e-4, guidance_size_scale=0.0)
    with pytest.raises(TypeError, match="env_kwargs"):
        controller_env_kwargs(types.SimpleNamespace(env_kwargs=[("guidance_size_weight", 1.0)]))


def test_from_weights_keeps_the_runs_progress_only_when_asked(tmp_path):
    # the campaign's DAgger stage refines a PPO checkpoint; keep_progress lets PPO resume from the result
    venv = make_formation_vec_env(1, seed=0, **{**EASY, "num_uavs": 2, "max_steps": 8})
    model = MAPPO(venv, n_steps=8, batch_size=16, n_epochs=1, seed=0, actor_lr_scale=0.1)
    model.num_timesteps = 12345
    model.save(tmp_path / "run.zip")
    kept = MAPPO.from_weights(str(tmp_path / "run.zip"), venv, keep_progress=True)
    fresh = MAPPO.from_weights(str(tmp_path / "run.zip"), venv)
    assert (kept.num_timesteps, kept.actor_lr_scale, len(kept.policy.optimizer.param_groups)) == (12345, 0.1, 2)
    assert (fresh.num_timesteps, fresh.actor_lr_scale, len(fresh.policy.optimizer.param_groups)) == (0, 1.0, 1)
    kept.save(tmp_path / "kept.zip")
    resumed = MAPPO.load(tmp_path / "kept.zip", env=venv, device="cpu")  # what train_mappo --resume does
    assert (resumed.num_timesteps, resumed.actor_lr_scale) == (12345, 0.1)
    for a, b in zip(resumed.policy.parameters(), model.policy.parameters()):
        assert torch.equal(a, b)
    venv.close()


def test_controller_brakes_where_its_recorded_mask_is_empty_as_the_env_does():
    from gym_uav_formation.action_mask import BRAKE_REFINEMENT, MaskConfig

    env_kw = {**EASY, "sensing": "analytic", "obstacles": "high", "num_uavs": 6, "max_steps": 8}
    venv = make_formation_vec_env(1, seed=0, **env_kw)
    model = MAPPO(venv, n_steps=8, batch_size=24, n_epochs=1, seed=0)
    venv.close()
    env = FormationTrackingEnv(**env_kw)
    obs, _ = env.reset(seed=104)
    agents = list(obs)
    plain = PolicyController(model.policy).act(obs)
    closed = MaskConfig(margin=20.0, fallback_brake=True)  # every row boxed in
    for script in (False, True):
        ctrl = PolicyController(model.policy, mask_config=closed, torchscript=script)
        ctrl.reset({"env": env})
        got = ctrl.act(obs)
        assert all(np.array_equal(got[a]["refine"], BRAKE_REFINEMENT.astype(np.float32)) for a in agents)
    # the usual margin: only the rows with no clear primitive brake, the rest is the network's action
    ctrl = PolicyController(model.policy, mask_config=MaskConfig(fallback_brake=True))
    ctrl.reset({"env": env})
    got = ctrl.act(obs)
    assert not ctrl._boxed.all()
    for a, boxed in zip(agents, ctrl._boxed):
        if not boxed:
            assert got[a]["primitive"] == plain[a]["primitive"]
            np.testing.assert_allclose(got[a]["refine"], plain[a]["refine"])
    with pytest.raises(ValueError, match="needs the mask"):
        PolicyController(model.policy, mask_config=closed, primitive_mask=False)
    env.close()
