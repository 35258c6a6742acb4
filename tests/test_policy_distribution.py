"""HybridActionDistribution (paper IV.F, eq. 4 and 9) and its use as an SB3 drop-in."""

from __future__ import annotations

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

import gymnasium as gym  # noqa: E402
from gymnasium import spaces  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.policies import ActorCriticPolicy  # noqa: E402
from torch import nn  # noqa: E402
from torch.distributions import Categorical, Normal  # noqa: E402

from policies.distribution import HybridActionDistribution  # noqa: E402

torch.set_num_threads(1)

K, R, LATENT = 15, 9, 32


def build(batch: int = 8, seed: int = 0, log_std_init: float = -0.5, **kw):
    torch.manual_seed(seed)
    dist = HybridActionDistribution(K, R, **kw)
    logits_net, emb, mlp, log_std = dist.proba_distribution_net(LATENT, log_std_init=log_std_init)
    # spread the logits and the log_std so that the checks are not trivial
    with torch.no_grad():
        nn.init.normal_(logits_net.weight, std=0.5)
        nn.init.normal_(mlp[-1].weight, std=0.3)
        log_std.copy_(torch.linspace(-1.0, 0.3, R))
    latent = torch.randn(batch, LATENT)
    dist.proba_distribution(logits_net(latent), latent)
    return dist, (logits_net, emb, mlp, log_std), latent


def by_hand(dist: HybridActionDistribution, modules, latent: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    logits_net, emb, mlp, log_std = modules
    k = actions[:, 0].round().clamp(0, K - 1).long()
    cat = Categorical(logits=logits_net(latent))
    mean = mlp(torch.cat([emb(k), latent], dim=-1))
    normal = Normal(mean, log_std.exp().expand_as(mean))
    return cat.log_prob(k) + normal.log_prob(actions[:, 1:]).sum(-1)


def test_net_modules_and_shapes() -> None:
    dist, (logits_net, emb, mlp, log_std), latent = build(log_std_init=-0.5)
    assert isinstance(logits_net, nn.Linear) and logits_net.out_features == K
    assert isinstance(emb, nn.Embedding) and emb.num_embeddings == K
    assert isinstance(log_std, nn.Parameter) and log_std.shape == (R,)
    fresh = HybridActionDistribution()
    *_, ls = fresh.proba_distribution_net(LATENT, log_std_init=-0.5)
    assert torch.all(ls == -0.5)
    for a in (dist.sample(), dist.mode(), dist.get_actions(deterministic=True), dist.get_actions()):
        assert a.shape == (8, 1 + R) and a.dtype == torch.float32
        k = a[:, 0]
        assert torch.all(k == k.round()) and k.min() >= 0 and k.max() <= K - 1


def test_log_prob_matches_torch_by_hand() -> None:
    dist, modules, latent = build()
    g = torch.Generator().manual_seed(3)
    k = torch.randint(0, K, (8,), generator=g).float()
    u = torch.randn(8, R, generator=g) * 1.5  # unclipped, partly outside [-1, 1]
    actions = torch.cat([k[:, None], u], dim=1)
    torch.testing.assert_close(dist.log_prob(actions), by_hand(dist, modules, latent, actions))
    lp_d, lp_p = dist.log_prob_parts(actions)
    torch.testing.assert_close(lp_d + lp_p, dist.log_prob(actions))


def test_log_prob_rounds_and_clips_the_index() -> None:
    dist, modules, latent = build()
    u = torch.randn(8, R)
    raw = torch.tensor([0.4, 2.6, -3.0, 14.49, 20.0, 6.5, 7.5, 1.0])
    exact = torch.tensor([0.0, 3.0, 0.0, 14.0, 14.0, 6.0, 8.0, 1.0])  # half to even, like np.rint
    assert torch.equal(exact, torch.from_numpy(np.clip(np.rint(raw.numpy()), 0, K - 1)))
    torch.testing.assert_close(
        dist.log_prob(torch.cat([raw[:, None], u], 1)), dist.log_prob(torch.cat([exact[:, None], u], 1))
    )


def test_entropy_parts_match_torch() -> None:
    dist, (logits_net, _, _, log_std), latent = build()
    h_d, h_p = dist.entropy_parts()
    torch.testing.assert_close(h_d, Categorical(logits=logits_net(latent)).entropy())
    torch.testing.assert_close(h_p, Normal(torch.zeros(8, R), log_std.exp().expand(8, R)).entropy().sum(-1))
    torch.testing.assert_close(dist.entropy(), 1.0 * h_d + 0.1 * h_p)
    weighted, *_ = build(entropy_weights=(0.5, 2.0))
    hd2, hp2 = weighted.entropy_parts()
    torch.testing.assert_close(weighted.entropy(), 0.5 * hd2 + 2.0 * hp2)
    # the FACTS figure: 9 dims at std 1 is about 12.8 nats
    unit, *_ = build(log_std_init=0.0)
    with torch.no_grad():
        unit.log_std.zero_()
    assert unit.entropy_parts()[1][0].item() == pytest.approx(9 * 0.5 * math.log(2 * math.pi * math.e), rel=1e-6)


def test_monte_carlo_joint_entropy() -> None:
    """E[-log pi(a)] over samples = H_d + H_p exactly (log_std does not depend on k)."""
    dist, modules, latent = build(batch=4, seed=1)
    logits_net, emb, mlp, log_std = modules
    n = 4000
    rep = latent.repeat(n, 1)
    with torch.no_grad():
        dist.proba_distribution(logits_net(rep), rep)
        nll = -dist.log_prob(dist.sample()).view(n, 4)
        h_d, h_p = dist.entropy_parts()
    est, sem = nll.mean(0), nll.std(0) / math.sqrt(n)
    truth = (h_d + h_p).view(n, 4)[0]
    assert torch.all((est - truth).abs() < 5 * sem + 1e-3), (est, truth, sem)


def test_mode_is_deterministic_and_is_the_argmax_mean() -> None:
    dist, (logits_net, emb, mlp, _), latent = build()
    a, b = dist.mode(), dist.mode()
    assert torch.equal(a, b)
    k = logits_net(latent).argmax(-1)
    assert torch.equal(a[:, 0].long(), k)
    torch.testing.assert_close(a[:, 1:], mlp(torch.cat([emb(k), latent], -1)))
    assert torch.equal(dist.actions_from_params(logits_net(latent), latent, deterministic=True), a)


def test_refine_means_all_matches_one_primitive_at_a_time() -> None:
    dist, _, latent = build()
    every = dist.refine_means_all()
    assert every.shape == (latent.shape[0], K, R)
    for k in range(K):
        torch.testing.assert_close(every[:, k], dist.refine_mean(torch.full((latent.shape[0],), k)))


def test_sample_log_prob_consistency() -> None:
    dist, modules, latent = build(batch=64)
    logits_net = modules[0]
    torch.manual_seed(9)
    actions, lp = dist.log_prob_from_params(logits_net(latent), latent)
    assert actions.shape == (64, 1 + R) and torch.isfinite(lp).all()
    torch.testing.assert_close(lp, by_hand(dist, modules, latent, actions))
    # samples vary; refinements are unclipped Gaussian draws
    assert len(set(actions[:, 0].tolist())) > 1
    assert not torch.equal(dist.sample(), dist.sample())


def test_gradients_reach_every_module() -> None:
    dist, (logits_net, emb, mlp, log_std), latent = build()
    latent.requires_grad_(True)
    dist.proba_distribution(logits_net(latent), latent)
    actions = dist.sample().detach()
    (dist.log_prob(actions).sum() + dist.entropy().sum()).backward()
    k_used = actions[:, 0].long().unique()
    for name, p in [("logits", logits_net.weight), ("log_std", log_std), ("latent", latent)] + [
        (f"mlp.{n}", q) for n, q in mlp.named_parameters()
    ]:
        assert p.grad is not None and torch.isfinite(p.grad).all() and p.grad.abs().sum() > 0, name
    assert emb.weight.grad[k_used].abs().sum(-1).gt(0).all()


# ----------------------------------------------------------------------------- SB3 drop-in
class HybridPolicy(ActorCriticPolicy):
    """What the lead's policy does: override _build and _get_action_dist_from_latent."""

    def _build(self, lr_schedule) -> None:
        self._build_mlp_extractor()
        self.action_dist = HybridActionDistribution(n_primitives=K, refine_dim=R)
        self.action_net, self.primitive_embedding, self.refine_net, self.log_std = self.action_dist.proba_distribution_net(
            latent_dim=self.mlp_extractor.latent_dim_pi, log_std_init=-0.5
        )
        self.value_net = nn.Linear(self.mlp_extractor.latent_dim_vf, 1)
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    def _get_action_dist_from_latent(self, latent_pi: torch.Tensor) -> HybridActionDistribution:
        return self.action_dist.proba_distribution(self.action_net(latent_pi), latent_pi)


class ToyHybridEnv(gym.Env):
    """Flat hybrid action Box [index in [0, 14], refine in [-1, 1]^9], reward for primitive 3."""

    observation_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
    action_space = spaces.Box(
        np.array([0.0] + [-1.0] * R, np.float32), np.array([K - 1.0] + [1.0] * R, np.float32), dtype=np.float32
    )

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._t = 0
        return self.observation_space.sample(), {}

    def step(self, action):
        assert self.action_space.contains(np.asarray(action, np.float32))  # SB3 clipped it
        k = int(np.clip(np.rint(action[0]), 0, K - 1))
        self._t += 1
        return self.observation_space.sample(), float(k == 3), False, self._t >= 16, {}


def test_sb3_policy_interface() -> None:
    env = ToyHybridEnv()
    policy = HybridPolicy(env.observation_space, env.action_space, lambda _: 3e-4)
    names = {n.split(".")[0] for n, _ in policy.named_parameters()}
    assert {"action_net", "primitive_embedding", "refine_net", "log_std", "value_net"} <= names
    obs = torch.rand(5, 4) * 2 - 1
    actions, values, log_prob = policy(obs)
    assert actions.shape == (5, 1 + R) and values.shape == (5, 1) and log_prob.shape == (5,)
    v2, lp2, ent = policy.evaluate_actions(obs, actions)
    torch.testing.assert_close(lp2, log_prob)
    assert ent.shape == (5,) and torch.isfinite(ent).all()
    det1, _ = policy.predict(obs.numpy(), deterministic=True)
    det2, _ = policy.predict(obs.numpy(), deterministic=True)
    assert det1.shape == (5, 1 + R) and np.array_equal(det1, det2)
    assert np.all(det1 >= env.action_space.low) and np.all(det1 <= env.action_space.high)
    dist = policy.get_distribution(obs)
    assert isinstance(dist, HybridActionDistribution)
    assert dist.get_actions(deterministic=False).shape == (5, 1 + R)


def test_ppo_rollout_buffer_log_probs_match_evaluate_actions() -> None:
    """PPO stores the unclipped action with its log-prob; re-evaluating it gives the same value."""
    env = ToyHybridEnv()
    model = PPO(HybridPolicy, env, n_steps=64, batch_size=32, n_epochs=1, learning_rate=0.0, device="cpu", seed=0)
    model.learn(total_timesteps=64)
    buf = model.rollout_buffer
    acts = torch.as_tensor(buf.actions.reshape(-1, 1 + R))
    obs = torch.as_tensor(buf.observations.reshape(-1, 4))
    assert (acts[:, 1:].abs() > 1).any()  # unclipped refinements reached the buffer
    with torch.no_grad():
        _, lp, ent = model.policy.evaluate_actions(obs, acts)
    torch.testing.assert_close(lp, torch.as_tensor(buf.log_probs.reshape(-1)), atol=1e-5, rtol=1e-5)
    assert torch.isfinite(ent).all()


# ---------------------------------------------------------------- primitive mask
def _masked(batch: int = 64, seed: int = 1):
    dist, modules, latent = build(batch=batch, seed=seed)
    g = torch.Generator().manual_seed(seed)
    mask = (torch.rand(batch, K, generator=g) < 0.4).to(torch.int8)
    mask[0] = 0  # an absorbing slot's all-zero mask: unmasked
    mask[1] = 0
    mask[1, 3] = 1  # only one primitive allowed
    raw_logits = modules[0](latent)
    dist.proba_distribution(raw_logits, latent, primitive_mask=mask)
    return dist, modules, latent, mask, raw_logits


def test_masked_log_prob_and_entropy_match_a_direct_computation() -> None:
    dist, modules, latent, mask, raw = _masked()
    allowed = mask.bool() | ~mask.bool().any(dim=1, keepdim=True)
    # the categorical over the allowed primitives only, from the raw logits, by hand
    p = torch.where(allowed, raw.exp(), torch.zeros_like(raw))
    p = p / p.sum(dim=1, keepdim=True)
    h_direct = -(torch.where(allowed, p * p.log(), torch.zeros_like(p))).sum(dim=1)
    h_d, _ = dist.entropy_parts()
    torch.testing.assert_close(h_d, h_direct, rtol=1e-5, atol=1e-6)
    assert float(h_d[1]) == pytest.approx(0.0, abs=1e-6)  # one allowed primitive: no choice
    torch.testing.assert_close(h_d[0], Categorical(logits=raw[0]).entropy())  # all-zero row: unmasked
    k = torch.stack([torch.multinomial(allowed[i].float(), 1)[0] for i in range(len(mask))])
    u = torch.randn(len(mask), R).clamp(-1, 1)
    actions = torch.cat([k.float()[:, None], u], dim=1)
    lp = dist.log_prob(actions)
    lp_p = Normal(dist.refine_mean(k), dist.log_std.exp()).log_prob(u).sum(dim=1)
    torch.testing.assert_close(lp, p[torch.arange(len(k)), k].log() + lp_p, rtol=1e-5, atol=1e-5)


def test_a_masked_primitive_is_never_sampled_nor_the_mode() -> None:
    dist, _, _, mask, _ = _masked(batch=16, seed=2)
    allowed = mask.bool() | ~mask.bool().any(dim=1, keepdim=True)
    torch.manual_seed(0)
    for _ in range(300):
        k = dist.sample()[:, 0].long()
        assert bool(allowed[torch.arange(len(k)), k].all())
    k = dist.mode()[:, 0].long()
    assert bool(allowed[torch.arange(len(k)), k].all())
    assert int(dist.mode()[1, 0]) == 3


def test_masked_gradients_are_finite() -> None:
    dist, modules, latent, mask, _ = _masked(batch=8, seed=3)
    actions = dist.sample()
    (dist.log_prob(actions).sum() + dist.entropy().sum()).backward()
    for m in modules[:3]:
        for prm in m.parameters():
            assert prm.grad is not None and torch.isfinite(prm.grad).all()
