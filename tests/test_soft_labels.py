"""Per-primitive expert labels (PrimitiveMapper.per_primitive) and the soft behaviour-cloning loss."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytest.importorskip("stable_baselines3")

from gym_uav_formation.action_mask import MaskConfig  # noqa: E402
from gym_uav_formation.baselines import LocalPlannerController, PrimitiveMapper, VRBController  # noqa: E402
from gym_uav_formation.envs import FormationTrackingEnv  # noqa: E402
from policies.imitation import Dataset, _soft_targets, behaviour_clone, collect  # noqa: E402
from policies.mappo import MAPPO  # noqa: E402
from policies.vec_env import make_formation_vec_env  # noqa: E402

ENV = dict(scenario="paper-high", num_uavs=3, dynamics="kinematic", max_steps=8, max_agents=4,
           mask_config=MaskConfig(horizon=2.0, open_far_face=True))


def test_per_primitive_is_the_best_candidate_of_each_primitive_and_agrees_with_the_action():
    env = FormationTrackingEnv(scenario="paper-high", num_uavs=4, dynamics="kinematic")
    env.reset(seed=5)
    mapper = PrimitiveMapper(env, obstacle_margin=0.4, neighbour_margin=0.5)
    rng = np.random.default_rng(0)
    goal = env.world.state.pos + rng.normal(0, 0.8, (4, 3))
    vel = rng.normal(0, 1.0, (4, 3))
    refine, cost = mapper.per_primitive(goal, vel)
    index, cand, cand_cost = mapper.scored(goal, vel)
    for i in range(4):  # a second implementation: a loop over each primitive's candidates
        for k in range(15):
            mine = np.flatnonzero(index[i] == k)
            j = mine[np.argmin(cand_cost[i, mine])]
            assert cost[i, k] == pytest.approx(cand_cost[i, j], rel=1e-6)
            assert np.array_equal(refine[i, k], cand[i, j].astype(np.float32))
    k_act, u_act = mapper(goal, vel)
    assert np.array_equal(k_act, np.argmin(cost, axis=1))
    assert np.array_equal(u_act, refine[np.arange(4), k_act])
    with pytest.raises(ValueError, match="primitives='all'"):
        PrimitiveMapper(env, primitives="nearest").per_primitive(goal, vel)
    env.close()


def test_soft_targets_keep_only_allowed_primitives():
    cost = np.array([[0.0, 1e-3, 5e-3, 0.0], [0.2, 0.1, 0.3, 0.4]], np.float32)
    mask = np.array([[0, 1, 1, 1], [0, 0, 0, 0]], np.int8)  # row 1 allows nothing: then everything
    arrays = {"cost_all": cost, "primitive_mask": mask, "refine_all": np.zeros((2, 4, 9), np.float32)}
    target, allowed, _, masked_cost = _soft_targets(arrays, np.arange(2), temperature=1e-3)
    assert torch.equal(allowed, torch.tensor([[0, 1, 1, 1], [1, 1, 1, 1]], dtype=torch.float32))
    e = np.exp(-np.array([1e-3, 5e-3, 0.0]) / 1e-3)  # row 0 relative to its allowed minimum (0 at k = 3)
    assert np.allclose(target[0].numpy(), [0.0, *(e / e.sum())], atol=1e-6)
    assert np.isinf(masked_cost[0, 0]) and np.allclose(masked_cost[0, 1:].numpy(), cost[0, 1:])
    e = np.exp(-(cost[1] - 0.1) / 1e-3)
    assert np.allclose(target[1].numpy(), e / e.sum(), atol=1e-6) and int(target[1].argmax()) == 1


def test_soft_labels_are_collected_and_the_soft_fit_matches_them(tmp_path):
    data = collect(ENV, LocalPlannerController, seeds=[0], soft_labels=True)
    arrays = data.arrays()
    n = len(data)
    assert arrays["refine_all"].shape == (n, 15, 9) and arrays["cost_all"].shape == (n, 15)
    assert arrays["primitive_mask"].shape == (n, 15) and data.has_soft_labels
    # the label flown is each sample's least-cost primitive and its refinement
    k = arrays["actions"][:, 0].astype(int)
    assert np.array_equal(k, arrays["cost_all"].argmin(axis=1))
    assert np.array_equal(arrays["actions"][:, 1:], arrays["refine_all"][np.arange(n), k])
    data.save(tmp_path / "d.npz")
    loaded = Dataset.load(tmp_path / "d.npz")
    assert loaded.has_soft_labels and np.array_equal(loaded.arrays()["cost_all"], arrays["cost_all"])

    torch.manual_seed(0)
    venv = make_formation_vec_env(1, seed=0, **ENV)
    policy = MAPPO(venv, seed=0, device="cpu", n_steps=8, batch_size=8).policy
    before = behaviour_clone(policy, arrays, epochs=1, learning_rate=0.0, loss="soft")[0]
    hist = behaviour_clone(policy, arrays, epochs=20, batch_size=12, learning_rate=3e-3, loss="soft")
    assert hist[-1]["soft_ce"] < before["soft_ce"] - 0.3, (before, hist[-1])
    assert hist[-1]["refine_mse_all"] < 0.5 * before["refine_mse_all"], (before, hist[-1])
    # the distribution it fits is the masked one: a masked primitive never gets probability
    obs = {key: torch.as_tensor(arrays[key][:32], dtype=torch.float32) for key in ("self", "voxels", "nodes", "edges", "mask", "state")}
    mask = torch.as_tensor(arrays["primitive_mask"][:32]).float()
    assert (mask < 0.5).any()  # paper-high with the 2 s mask masks something in the first decisions
    with torch.no_grad():
        dist = policy._get_action_dist_from_latent(policy.mlp_extractor.forward_actor(policy.extract_features(obs)), mask)
    assert float(dist.distribution.probs[mask < 0.5].max()) == 0.0
    venv.close()


def test_soft_labels_need_an_expert_that_has_them_and_a_dataset_that_has_them():
    with pytest.raises(TypeError, match="primitive_labels"):
        collect(ENV, VRBController, seeds=[0], soft_labels=True)
    hard = collect(ENV, LocalPlannerController, seeds=[0]).arrays()
    assert "cost_all" not in hard
    venv = make_formation_vec_env(1, seed=0, **ENV)
    policy = MAPPO(venv, seed=0, device="cpu", n_steps=8, batch_size=8).policy
    with pytest.raises(ValueError, match="soft labels"):
        behaviour_clone(policy, hard, epochs=1, loss="soft")
    venv.close()


def test_merged_datasets_keep_soft_labels_only_when_both_have_them():
    soft_a = collect(ENV, LocalPlannerController, seeds=[0], soft_labels=True)
    soft_b = collect(ENV, LocalPlannerController, seeds=[1], soft_labels=True)
    hard = collect(ENV, LocalPlannerController, seeds=[1])
    n_a, n_b = len(soft_a), len(soft_b)
    both = Dataset().merge(soft_a).merge(soft_b)
    assert len(both) == n_a + n_b and both.has_soft_labels
    arrays = both.arrays()
    assert arrays["cost_all"].shape == (n_a + n_b, 15)
    assert np.array_equal(arrays["actions"][n_a:], soft_b.arrays()["actions"])
    mixed = Dataset().merge(collect(ENV, LocalPlannerController, seeds=[0], soft_labels=True)).merge(hard)
    assert len(mixed) == n_a + len(hard) and not mixed.has_soft_labels and "cost_all" not in mixed.arrays()
    # the hard labels of a soft collection are the expert's own actions
    assert np.array_equal(hard.arrays()["actions"], soft_b.arrays()["actions"])


def test_safe_ce_mse_reports_the_unsafe_mass_it_penalises_and_lowers_it():
    data = collect({**ENV, "max_steps": 12}, LocalPlannerController, seeds=[0, 1], soft_labels=True)
    arrays = data.arrays()
    cost, allowed = arrays["cost_all"].astype(np.float64), arrays["primitive_mask"] > 0
    allowed |= ~allowed.any(axis=1, keepdims=True)
    best = np.where(allowed, cost, np.inf).min(axis=1, keepdims=True)
    unsafe = (cost - best > 1.0) & allowed
    assert unsafe.any()  # paper-high: the expert rules some allowed primitives out
    torch.manual_seed(0)
    venv = make_formation_vec_env(1, seed=0, **ENV)
    policy = MAPPO(venv, seed=0, device="cpu", n_steps=8, batch_size=8).policy
    n = len(data)
    with torch.no_grad():  # a direct computation of the student's probability on those primitives
        obs = {k: torch.as_tensor(arrays[k], dtype=torch.float32) for k in ("self", "voxels", "nodes", "edges", "mask", "state")}
        obs["voxels"] = obs["voxels"] / 255.0
        latent = policy.mlp_extractor.forward_actor(policy.extract_features(obs))
        probs = policy._get_action_dist_from_latent(latent, torch.as_tensor(allowed).float()).distribution.probs.numpy()
    direct = float((probs * unsafe).sum(axis=1).mean())
    before = behaviour_clone(policy, arrays, epochs=1, batch_size=n, learning_rate=0.0, loss="safe-ce-mse")[0]
    assert before["unsafe_mass"] == pytest.approx(direct, rel=1e-4)
    hist = behaviour_clone(policy, arrays, epochs=20, batch_size=16, learning_rate=3e-3, loss="safe-ce-mse")
    assert hist[-1]["unsafe_mass"] < 0.5 * before["unsafe_mass"], (before, hist[-1])
    assert hist[-1]["primitive_ce"] < before["primitive_ce"] - 0.3
    with pytest.raises(ValueError, match="unsafe_weight"):
        behaviour_clone(policy, arrays, epochs=1, loss="safe-ce-mse", unsafe_weight=-1.0)
    venv.close()
