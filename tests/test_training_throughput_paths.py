"""The throughput work's code paths compute what the plain paths compute.

The light voxel front end, the compact rollout buffer (voxels pooled once on ``add``), the trimmed
graph padding and the learner threads must not change log-probs, values or embeddings, and older
checkpoints must load with the architecture they were trained with.
"""

import numpy as np
import pytest
import torch

from gym_uav_formation.envs import FormationTrackingEnv
from policies.controllers import PolicyController
from policies.features import VOXEL_PRESETS, GraphFeaturesExtractor, pool_voxels
from policies.graph_attention import ConflictAwareGAT, real_rows
from policies.mappo import MAPPO
from policies.rollout_buffer import CompactDictRolloutBuffer
from policies.vec_env import make_formation_vec_env

torch.set_num_threads(1)
VOXEL_ENV = dict(scenario="paper-low", num_uavs=3, obstacles="low", dynamics="kinematic", sensing="analytic",
                 max_steps=16)
LIGHT = dict(features_extractor_kwargs=dict(voxel_preset="light"))


def test_light_preset_with_compact_buffer_keeps_first_epoch_ratios_at_one():
    venv = make_formation_vec_env(1, seed=0, **VOXEL_ENV)
    model = MAPPO(venv, n_steps=16, batch_size=24, n_epochs=1, seed=0, policy_kwargs=LIGHT)
    assert isinstance(model.rollout_buffer, CompactDictRolloutBuffer)
    model.learn(96)
    fe = model.policy.features_extractor
    assert model.rollout_buffer.observations["voxels"].shape[1:] == fe.pooled_voxel_shape == (3, 13, 25)
    # rollouts saw raw 50 x 100 maps, the update read the pooled ones: same log-probs
    assert model.initial_ratio_deviation < 1e-5
    venv.close()


def test_pooled_and_raw_voxels_give_the_same_features():
    env = FormationTrackingEnv(**VOXEL_ENV)
    obs, _ = env.reset(seed=4)
    batch = {k: torch.as_tensor(np.stack([obs[a][k] for a in obs])) for k in ("self", "voxels", "nodes", "edges", "mask")}
    for preset in VOXEL_PRESETS:
        fe = GraphFeaturesExtractor(env.observation_space(env.agents[0]), voxel_preset=preset)
        pooled = dict(batch, voxels=torch.as_tensor(fe.pool_voxels_numpy(batch["voxels"].numpy())))
        with torch.no_grad():
            torch.testing.assert_close(fe.actor_features(pooled), fe.actor_features(batch), rtol=0, atol=0)
        with pytest.raises(ValueError, match="expected the raw"):
            fe.actor_features(dict(batch, voxels=batch["voxels"][:, :, :40]))
    env.close()


def test_unknown_voxel_preset_is_named():
    env = FormationTrackingEnv(**VOXEL_ENV)
    with pytest.raises(ValueError, match="voxel_preset must be one of"):
        GraphFeaturesExtractor(env.observation_space(env.possible_agents[0]), voxel_preset="tiny")
    env.close()


def test_trimmed_graph_equals_the_full_padded_graph():
    torch.manual_seed(0)
    gat = ConflictAwareGAT(node_dim=10, hidden_dim=32, num_layers=2, heads=4)
    b, m = 7, 16
    nodes, edges = torch.randn(b, m, 10), torch.rand(b, m) * 5
    mask = torch.zeros(b, m)
    for i, real in enumerate([1, 3, 6, 6, 2, 5, 4]):
        mask[i, :real] = 1
    nodes[mask == 0] = 1e6  # garbage in the padding must not matter either way
    assert real_rows(mask) == 6
    with torch.no_grad():
        full = gat.node_embeddings(nodes, edges, mask)[:, 0]
        torch.testing.assert_close(gat(nodes, edges, mask), full, rtol=1e-6, atol=1e-6)
    assert real_rows(torch.zeros(3, 16)) == 1  # all padding: still one row (a zero embedding)


def test_critic_ignores_trimmed_dead_slots():
    env = FormationTrackingEnv(scenario="paper-low", num_uavs=4, obstacles="none", dynamics="kinematic", sensing=None)
    env.reset(seed=0)
    venv = make_formation_vec_env(1, seed=0, scenario="paper-low", num_uavs=4, obstacles="none", dynamics="kinematic",
                                  sensing=None)
    fe = GraphFeaturesExtractor(venv.observation_space, use_voxels=False)
    state = torch.as_tensor(np.stack([env.state()] * 2))
    slots = state[:, : fe.max_agents * 11].reshape(2, fe.max_agents, 11)
    with torch.no_grad():  # the untrimmed mean pool over all 16 slots, by hand
        emb = fe.slot_net(slots) * slots[..., -1:]
        pooled = emb.sum(1) / slots[..., -1:].sum(1).clamp(min=1.0)
        ref = fe.pool_net(torch.cat([pooled, state[:, -4:]], dim=1))
        torch.testing.assert_close(fe.critic_features(state), ref, rtol=1e-6, atol=1e-6)
    env.close()
    venv.close()


def test_learner_threads_apply_to_updates_only():
    seen = []
    venv = make_formation_vec_env(1, seed=0, **{**VOXEL_ENV, "sensing": None})
    model = MAPPO(venv, n_steps=8, batch_size=24, n_epochs=1, seed=0, learner_threads=2,
                  policy_kwargs=dict(features_extractor_kwargs=dict(use_voxels=False)))
    original = MAPPO._train
    model._train = lambda: (seen.append(torch.get_num_threads()), original(model))
    model.learn(24)
    assert seen == [2] and torch.get_num_threads() == 1
    venv.close()


def test_shipped_checkpoint_loads_with_the_paper_front_end():
    from policies.controllers import load_pretrained

    fe = load_pretrained().policy.features_extractor  # saved before presets existed: no voxel kwargs stored
    assert fe.voxel_pool == VOXEL_PRESETS["paper"]["pool"] == 2
    assert fe.voxel_net.stem.fuse.out_channels == 16 and fe.voxel_net.head.in_features == 96


def test_short_training_with_voxels_improves_the_return():
    """The light voxel front end in the loop (the other short test runs without voxels): a few thousand
    steps on the obstacle field learn to follow the target (crash cost 5, as in test_mappo)."""
    from test_mappo import episode_return

    learn = dict(VOXEL_ENV, crash_penalty=5.0)
    kw = dict(policy_kwargs=LIGHT, n_steps=32, batch_size=96, n_epochs=4)
    before = episode_return(PolicyController(MAPPO(make_formation_vec_env(1, seed=0, **learn), seed=0, **kw).policy),
                            **learn)
    venv = make_formation_vec_env(1, seed=0, **learn)
    model = MAPPO(venv, seed=0, **kw)
    model.learn(6000)
    after = episode_return(PolicyController(model.policy), **learn)
    venv.close()
    assert after > before + 0.5 * abs(before), (before, after)


def test_pooling_matches_a_block_loop_and_keeps_the_edge_rows():
    rng = np.random.default_rng(0)
    x = rng.random((2, 3, 50, 100)).astype(np.float32)
    got = pool_voxels(torch.as_tensor(x), 4).numpy()
    assert got.shape == (2, 3, 13, 25)
    for i in range(13):
        for j in range(25):
            block = x[:, :, 4 * i:4 * i + 4, 4 * j:4 * j + 4]  # the last row of blocks holds 2 rows
            np.testing.assert_allclose(got[:, 0, i, j], block[:, 0].min(axis=(1, 2)), rtol=1e-6)
            np.testing.assert_allclose(got[:, 1, i, j], block[:, 1].max(axis=(1, 2)), rtol=1e-6)
            np.testing.assert_allclose(got[:, 2, i, j], block[:, 2].mean(axis=(1, 2)), rtol=1e-5)


def test_a_trace_made_on_few_real_rows_serves_more_rows():
    """Tracing bakes shapes in: the trimmed graph must not freeze the example's row count."""
    from policies.export import DeterministicActor, example_inputs

    venv = make_formation_vec_env(1, seed=0, **VOXEL_ENV)
    model = MAPPO(venv, n_steps=8, batch_size=24, seed=0, policy_kwargs=LIGHT)
    venv.close()
    actor = DeterministicActor(model.policy).eval()
    example = list(example_inputs(model.policy, batch=3))
    example[4] = torch.zeros_like(example[4])
    example[4][:, :2] = 1  # two real rows in the example
    inputs = list(example_inputs(model.policy, batch=3))
    inputs[4] = torch.zeros_like(inputs[4])
    inputs[4][:, :7] = 1
    with torch.no_grad():
        traced = torch.jit.trace(actor, tuple(example))
        k_e, r_e = actor(*inputs)
        k_t, r_t = traced(*inputs)
    torch.testing.assert_close(k_t, k_e)
    torch.testing.assert_close(r_t, r_e, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("k", [2, 5])
def test_whole_block_pooling_is_bit_identical_to_the_pooling_kernels(k):
    # the fast path (strided views) must give the kernels' numbers exactly: checkpoints were trained,
    # and episodes recorded, with them
    from policies.features import _pool_voxels_ceil

    rng = np.random.default_rng(k)
    x = rng.random((6, 3, 50, 100)).astype(np.float32)
    x[:, 1] *= rng.random((6, 50, 100)) > 0.7  # sparse columns, as the sensor gives
    x = torch.as_tensor(x)
    got, want = pool_voxels(x, k), _pool_voxels_ceil(x, k)
    assert got.shape == want.shape == (6, 3, 50 // k, 100 // k)
    assert torch.equal(got, want)
