"""DAgger collection and behaviour cloning of the graph policy (policies.imitation)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytest.importorskip("stable_baselines3")

from gym_uav_formation.baselines import IAPFController  # noqa: E402
from policies.controllers import PolicyController  # noqa: E402
from policies.imitation import Dataset, Excursions, RefinementNoise, RelabelFar, behaviour_clone, collect  # noqa: E402
from policies.mappo import MAPPO  # noqa: E402
from policies.vec_env import make_formation_vec_env  # noqa: E402

ENV = dict(scenario="paper-low", num_uavs=3, dynamics="kinematic", sensing=None, max_steps=6, max_agents=4)


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    venv = make_formation_vec_env(1, seed=0, **ENV)
    m = MAPPO(venv, seed=0, device="cpu", n_steps=8, batch_size=8)
    yield m
    venv.close()


def test_returns_are_discounted_sums():
    data = Dataset()
    obs = {k: [np.zeros(2, np.float32)] * 3 for k in ("self", "voxels", "nodes", "edges", "mask")}
    data.add_episode(obs, [np.zeros(4)] * 3, [np.zeros(10)] * 3, [1.0, 2.0, 4.0], gamma=0.5)
    assert np.allclose(data.arrays()["returns"], [1 + 0.5 * 2 + 0.25 * 4, 2 + 0.5 * 4, 4.0])


def test_collect_labels_with_the_expert_and_cloning_fits_them(model):
    data = collect(ENV, IAPFController, seeds=[0, 1])
    arrays = data.arrays()
    assert len(data) == 2 * 3 * 6  # 2 episodes x 3 UAVs x 6 decisions, nobody crashed
    assert arrays["voxels"].dtype == np.uint8 and arrays["actions"].shape == (36, 10)
    assert np.all((arrays["actions"][:, 0] >= 0) & (arrays["actions"][:, 0] < 15))
    assert np.all(np.abs(arrays["actions"][:, 1:]) <= 1.0)
    # the stored label is what the expert does in that state: replaying seed 0 reproduces it
    replay = collect(ENV, IAPFController, seeds=[0]).arrays()
    assert np.array_equal(replay["actions"], arrays["actions"][: len(replay["actions"])])

    before = behaviour_clone(model.policy, arrays, epochs=1, learning_rate=0.0)[0]["nll"]  # lr 0: a pure evaluation
    hist = behaviour_clone(model.policy, arrays, epochs=25, batch_size=12, learning_rate=3e-3)
    assert hist[-1]["nll"] < before - 3.0, (before, hist[-1])
    assert hist[-1]["primitive_accuracy"] > 0.5


def test_dagger_round_flies_the_student(model):
    """With beta = 0 the student flies: the states differ from the expert's own episode, the labels are the expert's."""
    student = PolicyController(model.policy)
    flown = collect(ENV, IAPFController, seeds=[3], student=student, beta=0.0).arrays()
    expert = collect(ENV, IAPFController, seeds=[3]).arrays()
    assert np.array_equal(flown["self"][0], expert["self"][0])  # same start
    assert not np.allclose(flown["self"][-1], expert["self"][-1])  # then other states
    assert np.all(np.abs(flown["actions"][:, 1:]) <= 1.0)
    with pytest.raises(ValueError, match="empty"):
        behaviour_clone(model.policy, Dataset(), epochs=1)


class _Fixed:
    """A controller that gives every agent the same primitive and refinement, and counts its resets."""

    def __init__(self, refine: np.ndarray) -> None:
        self.refine, self.resets = refine, 0

    def reset(self, env_info=None) -> None:
        self.resets += 1

    def act(self, observations: dict) -> dict:
        return {a: {"primitive": 7, "refine": self.refine.astype(np.float32)} for a in observations}


def test_refinement_noise_has_the_given_spread_keeps_the_primitive_and_clips():
    agents = {f"uav_{i}": {} for i in range(400)}
    noisy = RefinementNoise(_Fixed(np.zeros(9)), std=0.05, seed=3)
    noisy.reset({"seed": 11})
    acts = noisy.act(agents)
    assert noisy.controller.resets == 1 and list(acts) == list(agents)
    u = np.stack([acts[a]["refine"] for a in agents])
    assert u.dtype == np.float32 and all(acts[a]["primitive"] == 7 for a in agents)
    # 3600 draws: the sample std within 5 % of 0.05 (its standard error is 1.2 %), the mean near 0
    assert abs(u.std() - 0.05) < 0.0025 and abs(u.mean()) < 0.005
    edge = RefinementNoise(_Fixed(np.ones(9)), std=0.5, seed=3)
    edge.reset({"seed": 11})
    v = np.stack([a["refine"] for a in edge.act(agents).values()])
    assert v.max() <= 1.0 and v.min() >= -1.0 and (v == 1.0).mean() > 0.45  # half the draws go past 1
    quiet = RefinementNoise(_Fixed(np.full(9, 0.3)), std=0.0)
    quiet.reset({"seed": 0})
    assert all(np.array_equal(a["refine"], np.full(9, 0.3, np.float32)) for a in quiet.act(agents).values())


def test_refinement_noise_replays_per_episode_seed():
    agents = {"uav_1": {}, "uav_0": {}}
    noisy = RefinementNoise(_Fixed(np.zeros(9)), std=0.1, seed=5)
    draws = []
    for episode in (4, 9, 4):
        noisy.reset({"seed": episode})
        draws.append(noisy.act(agents))
    assert all(np.array_equal(draws[0][a]["refine"], draws[2][a]["refine"]) for a in agents)
    assert not np.array_equal(draws[0]["uav_0"]["refine"], draws[1]["uav_0"]["refine"])
    # the draw order is the agents' sorted order, not the dict's
    noisy.reset({"seed": 4})
    swapped = noisy.act({"uav_0": {}, "uav_1": {}})
    assert all(np.array_equal(swapped[a]["refine"], draws[0][a]["refine"]) for a in agents)
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="refinement noise"):
            RefinementNoise(_Fixed(np.zeros(9)), std=bad)


def test_a_saved_dataset_loads_the_same_samples_and_grows(tmp_path):
    data = collect(ENV, IAPFController, seeds=[0])
    data.save(tmp_path / "d.npz")
    loaded = Dataset.load(tmp_path / "d.npz")
    a, b = data.arrays(), loaded.arrays()
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) and a[k].dtype == b[k].dtype for k in a)
    collect(ENV, IAPFController, seeds=[1], dataset=loaded)  # DAgger aggregates on top of a loaded run
    assert len(loaded) == 2 * len(data)
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="not a saved Dataset"):
        Dataset.load(tmp_path / "other.npz")


def test_ce_mse_cloning_fits_the_primitive_and_the_refinement_mean_and_leaves_log_std(model):
    arrays = collect(ENV, IAPFController, seeds=[0, 1]).arrays()
    policy = model.policy
    log_std = policy.action_dist.log_std.detach().clone()
    before = behaviour_clone(policy, arrays, epochs=1, learning_rate=0.0, loss="ce-mse")[0]
    hist = behaviour_clone(policy, arrays, epochs=25, batch_size=12, learning_rate=3e-3, loss="ce-mse")
    assert hist[-1]["primitive_ce"] < 0.5 * before["primitive_ce"], (before, hist[-1])
    assert hist[-1]["refine_mse"] < 0.5 * before["refine_mse"], (before, hist[-1])
    assert torch.equal(policy.action_dist.log_std.detach(), log_std)  # no gradient reaches it
    with pytest.raises(ValueError, match="loss"):
        behaviour_clone(policy, arrays, epochs=1, loss="mse")


def test_cosine_schedule_anneals_each_fit_to_zero(model):
    """lr_schedule="cosine": the rate after epoch e of E (S steps each) is lr (1 + cos(pi e / E)) / 2, 0 at the end;
    "constant" keeps it; anything else is refused before a step is taken."""
    policy = model.policy
    saved = {k: v.detach().clone() for k, v in policy.state_dict().items()}  # the fixture is shared: put it back
    arrays = collect(ENV, IAPFController, seeds=[0]).arrays()  # 18 samples: 3 batches of 6 per epoch
    try:
        hist = behaviour_clone(policy, arrays, epochs=4, batch_size=6, learning_rate=2e-3, lr_schedule="cosine")
        expected = [2e-3 * (1 + np.cos(np.pi * e / 4)) / 2 for e in (1, 2, 3, 4)]
        np.testing.assert_allclose([h["lr"] for h in hist], expected, atol=1e-12)
        flat = behaviour_clone(policy, arrays, epochs=2, batch_size=6, learning_rate=2e-3)
        assert [h["lr"] for h in flat] == [2e-3, 2e-3]
        before = {k: v.detach().clone() for k, v in policy.state_dict().items()}
        with pytest.raises(ValueError, match="lr_schedule"):
            behaviour_clone(policy, arrays, lr_schedule="step")
        assert all(torch.equal(before[k], v) for k, v in policy.state_dict().items())
    finally:
        policy.load_state_dict(saved)


def test_excursions_fly_their_windows_only_and_replay_per_episode():
    agents = [f"uav_{i}" for i in range(50)]
    exc = Excursions(_Fixed(np.full(9, 0.1)), probability=0.5, start=(2, 4), duration=(3, 5), speed=3.0, climb=0.75,
                     max_speed=7.5, seed=1)
    exc.reset({"seed": 8, "agents": agents})
    windows = dict(exc.windows)
    assert 10 < len(windows) < 40  # about half of the 50 (binomial: 25 +- 3.5)
    assert all(2 <= t0 <= 4 and 3 <= t1 - t0 <= 5 for t0, t1 in windows.values())
    allowed = np.ones(15, np.int8)
    allowed[8] = 0  # the top row above primitive 7 is masked for uav_1 only
    obs = {a: {"primitive_mask": (allowed if a == "uav_1" else np.ones(15, np.int8))} for a in agents}
    for t in range(10):
        acts = exc.act(obs)
        assert list(acts) == agents
        for a in agents:
            on = a in windows and windows[a][0] <= t < windows[a][1]
            u = acts[a]["refine"]
            if on:
                assert acts[a]["primitive"] == (7 if a == "uav_1" else 8)  # 7 = (2, 1): its top row is 8
                np.testing.assert_allclose(u[3:6], [0.4, 0.0, 0.1], rtol=1e-6)
                np.testing.assert_allclose(u[[0, 1, 2, 6, 7, 8]], 0.1, rtol=1e-6)
            else:
                assert acts[a]["primitive"] == 7 and np.allclose(u, 0.1)
    exc.reset({"seed": 8, "agents": list(reversed(agents))})
    assert exc.windows == windows  # the same episode seed, the same windows, whatever the agents' order
    exc.reset({"seed": 9, "agents": agents})
    assert exc.windows != windows
    for bad in (dict(probability=1.5), dict(duration=(5, 3)), dict(speed=8.0)):
        with pytest.raises(ValueError, match="excursion"):
            Excursions(_Fixed(np.zeros(9)), **{"probability": 0.1, **bad})


def test_relabel_far_takes_the_expert_only_beyond_its_radius():
    class Expert(_Fixed):
        def act(self, observations):
            return {a: {"primitive": 3, "refine": np.full(9, -0.5, np.float32)} for a in observations}

    expert, reference = Expert(np.zeros(9)), _Fixed(np.full(9, 0.2))
    labeller = RelabelFar(expert, reference, radius=5.0)
    labeller.reset({})
    assert expert.resets == reference.resets == 1
    own = np.zeros(36, np.float32)
    obs = {"uav_0": {"self": own}, "uav_1": {"self": own.copy()}, "uav_2": {"self": own.copy()}}
    obs["uav_1"]["self"][3:6] = [-4.0, -3.1, 0.0]  # 5.08 m from the target: far
    obs["uav_2"]["self"][3:6] = [3.0, 0.0, 3.9]  # 4.92 m: near
    labels = labeller.act(obs)
    assert list(labels) == list(obs)
    assert labels["uav_1"]["primitive"] == 3 and np.allclose(labels["uav_1"]["refine"], -0.5)
    for a in ("uav_0", "uav_2"):
        assert labels[a]["primitive"] == 7 and np.allclose(labels[a]["refine"], 0.2)
    assert labeller.relabelled == 1
    with pytest.raises(ValueError, match="radius"):
        RelabelFar(expert, reference, radius=0.0)


def _masked_ce_direct(policy, arrays: dict, masks: np.ndarray) -> float:
    """-log of the label's probability under the logits masked to the allowed primitives plus the label's own."""
    from policies.imitation import _batch

    with torch.no_grad():
        obs = _batch(arrays, np.arange(len(arrays["actions"])))
        logits = policy.action_net(policy.mlp_extractor(policy.extract_features(obs))[0]).double().numpy()
    labels = arrays["actions"][:, 0].astype(int)
    allowed = masks.astype(bool) | ~masks.astype(bool).any(axis=1, keepdims=True)
    allowed[np.arange(len(labels)), labels] = True
    z = np.where(allowed, logits, -np.inf)
    logp = z - z.max(axis=1, keepdims=True)
    logp -= np.log(np.exp(logp).sum(axis=1, keepdims=True))
    return float(-logp[np.arange(len(labels)), labels].mean())


def test_masked_ce_mse_is_the_cross_entropy_of_the_masked_distribution_with_the_label_allowed(model):
    """loss="masked-ce-mse": its cross-entropy (evaluated at lr 0) is the label's -log probability among the
    allowed primitives and the label, computed directly; a label its mask forbids stays finite; the
    unmasked loss is larger (it spreads over every primitive); a fit lowers it."""
    policy = model.policy
    saved = {k: v.detach().clone() for k, v in policy.state_dict().items()}
    arrays = dict(collect(ENV, IAPFController, seeds=[0, 1]).arrays())
    rng = np.random.default_rng(0)
    masks = (rng.random((len(arrays["actions"]), 15)) < 0.4).astype(np.int8)
    masks[:3] = 0  # rows that allow nothing allow everything
    labels = arrays["actions"][:, 0].astype(int)
    masks[3:9, labels[3:9]] = 0  # labels the mask forbids
    arrays["primitive_mask"] = masks
    n = len(labels)
    try:
        ev = behaviour_clone(policy, arrays, epochs=1, batch_size=n, learning_rate=0.0, loss="masked-ce-mse",
                             fit_value=False)[0]
        assert np.isfinite(ev["primitive_ce"])
        assert ev["primitive_ce"] == pytest.approx(_masked_ce_direct(policy, arrays, masks), rel=1e-5)
        plain = behaviour_clone(policy, arrays, epochs=1, batch_size=n, learning_rate=0.0, loss="ce-mse",
                                fit_value=False)[0]
        assert plain["primitive_ce"] > ev["primitive_ce"]
        assert plain["refine_mse"] == pytest.approx(ev["refine_mse"], rel=1e-6)  # the same refinement term
        hist = behaviour_clone(policy, arrays, epochs=20, batch_size=12, learning_rate=3e-3, loss="masked-ce-mse")
        assert hist[-1]["primitive_ce"] < 0.5 * ev["primitive_ce"]
    finally:
        policy.load_state_dict(saved)


def test_masked_ce_mse_recomputes_the_masks_from_the_stored_observations():
    """A dataset without primitive_mask: primitive_masks() rebuilds each sample's mask from its stored (uint8)
    voxels and graph, and agrees with the mask the env observed at that state; without mask_kwargs the fit
    refuses before it starts."""
    from gym_uav_formation.envs import FormationTrackingEnv
    from policies.imitation import primitive_masks

    from gym_uav_formation.action_mask import MaskConfig

    # a wide neighbour margin blocks some primitives from the start (at reset the obstacles are far)
    mask = MaskConfig(horizon=2.0, margin=1.0, neighbour_margin=2.0, neighbour_horizon=2.0, open_far_face=True)
    env_kw = dict(scenario="paper-high", num_uavs=3, dynamics="kinematic", max_steps=8, max_agents=4, mask_config=mask)
    arrays = collect(env_kw, IAPFController, seeds=[2], soft_labels=True).arrays()  # stores the observed mask
    env = FormationTrackingEnv(**env_kw)
    kwargs = env.mask_kwargs
    env.close()
    rebuilt = primitive_masks({k: v for k, v in arrays.items() if k != "primitive_mask"}, kwargs, batch=5)
    assert rebuilt.shape == arrays["primitive_mask"].shape and rebuilt.dtype == np.int8
    assert (rebuilt == arrays["primitive_mask"]).mean() >= 0.99  # voxels quantised to 1/255
    assert 0 < rebuilt.mean() < 1  # the test means something: some primitives are blocked, some are not
    hard = {k: v for k, v in arrays.items() if k not in ("primitive_mask", "refine_all", "cost_all")}
    with pytest.raises(ValueError, match="mask_kwargs"):
        behaviour_clone(None, hard, epochs=1, loss="masked-ce-mse")
