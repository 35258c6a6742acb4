"""The anchor to a warm start: the hybrid KL against torch.distributions, and the phase inside MAPPO."""

import copy

import pytest
import torch
from torch.distributions import Categorical, Normal, kl_divergence

from gym_uav_formation.envs import FormationTrackingEnv  # noqa: F401  (registers the env)
from policies.anchor import AnchorPhase, hybrid_kl
from policies.distribution import MASKED_LOGIT
from policies.mappo import MAPPO
from policies.vec_env import make_formation_vec_env

torch.set_num_threads(1)
EASY = dict(scenario="paper-low", num_uavs=3, obstacles="low", dynamics="kinematic", sensing="analytic", max_steps=16)


def reference_kl(tl, tm, ts, sl, sm, ss, mask=None):
    """Term by term with torch.distributions: KL of the categoricals + the teacher-weighted Gaussian KLs."""
    if mask is not None:
        tl, sl = tl.masked_fill(mask == 0, MASKED_LOGIT), sl.masked_fill(mask == 0, MASKED_LOGIT)
    ct, cs = Categorical(logits=tl), Categorical(logits=sl)
    b, k, d = tm.shape
    gauss = kl_divergence(Normal(tm, ts.exp().expand(b, k, d)), Normal(sm, ss.exp().expand(b, k, d))).sum(-1)
    return kl_divergence(ct, cs) + (ct.probs * gauss).sum(-1)


def test_hybrid_kl_matches_torch_distributions_with_and_without_a_mask():
    g = torch.Generator().manual_seed(0)
    b, k, d = 7, 15, 9
    tl, sl = torch.randn(b, k, generator=g) * 2, torch.randn(b, k, generator=g) * 2
    tm, sm = torch.randn(b, k, d, generator=g), torch.randn(b, k, d, generator=g)
    ts, ss = torch.randn(d, generator=g) * 0.5 - 1, torch.randn(d, generator=g) * 0.5 - 1
    torch.testing.assert_close(hybrid_kl(tl, tm, ts, sl, sm, ss), reference_kl(tl, tm, ts, sl, sm, ss))
    mask = (torch.rand(b, k, generator=g) > 0.4).float()
    mask[:, 0] = 1
    torch.testing.assert_close(hybrid_kl(tl, tm, ts, sl, sm, ss, mask), reference_kl(tl, tm, ts, sl, sm, ss, mask))
    assert torch.allclose(hybrid_kl(tl, tm, ts, tl, tm, ts), torch.zeros(b), atol=1e-6)  # KL(p || p) = 0
    assert (hybrid_kl(tl, tm, ts, sl, sm, ss) > 0).all()


def test_anchor_phase_pulls_a_drifted_actor_back_and_leaves_the_critic_alone():
    venv = make_formation_vec_env(1, seed=0, **EASY)
    model = MAPPO(venv, n_steps=16, batch_size=24, n_epochs=1, seed=0)
    teacher = copy.deepcopy(model.policy)
    with torch.no_grad():  # drift the student's actor away from the teacher
        model.policy.action_net.bias.add_(torch.linspace(-2, 2, 15))
        model.policy.log_std.add_(0.5)
    drifted = copy.deepcopy(model.policy)
    model.anchor = AnchorPhase(teacher, learning_rate=1e-2, epochs=8)
    value_before = copy.deepcopy(model.policy.value_net.state_dict())
    model.learning_rate = 0.0  # PPO itself moves nothing: what changes is the anchor phase's doing
    model.lr_schedule = lambda _: 0.0
    model.learn(32)
    first = model.logger.name_to_value["train/anchor_kl"]
    last = model.logger.name_to_value["train/anchor_kl_after"]
    assert 0 < last < first
    obs = next(iter(model.rollout_buffer.get(None))).observations
    with torch.no_grad():
        kl_drifted = float(model.anchor.kl(drifted, obs).mean())
        kl_now = float(model.anchor.kl(model.policy, obs).mean())
    assert kl_now < 0.5 * kl_drifted  # 2.25 -> 0.86 when written
    for key, val in model.policy.value_net.state_dict().items():
        torch.testing.assert_close(val, value_before[key])
    venv.close()


def test_cached_teacher_follows_the_shuffled_minibatches():
    """The teacher runs once per rollout; its cached rows must meet the student's rows of the same samples."""
    venv = make_formation_vec_env(1, seed=0, **EASY)
    model = MAPPO(venv, n_steps=16, batch_size=24, n_epochs=1, seed=0)
    with torch.no_grad():  # logits that vary from sample to sample (a fresh head's are all near 0), and no
        torch.manual_seed(0)  # zero biases: with them the voxel CNN's norms amplify a 1e-12 step on all-zero maps
        for p in model.policy.parameters():
            p.add_(0.05 * torch.randn_like(p))
        model.policy.action_net.weight.normal_(0.0, 0.3)
    teacher = copy.deepcopy(model.policy)
    with torch.no_grad():  # ... and a student whose KL to the teacher varies too: misaligned rows would show
        model.policy.action_net.weight.mul_(-1.0)
    model.anchor = AnchorPhase(teacher, learning_rate=1e-12, epochs=1)  # measures, moves nothing
    model.learning_rate = 0.0
    model.lr_schedule = lambda _: 0.0
    model.learn(16)
    obs = next(iter(model.rollout_buffer.get(None))).observations
    with torch.no_grad():
        direct = float(model.anchor.kl(model.policy, obs).mean())
    # 96 samples in 4 equal minibatches: the mean of their means is the mean over the buffer
    assert model.logger.name_to_value["train/anchor_kl"] == pytest.approx(direct, rel=1e-4)
    t_logits, t_means, t_log_std = model.anchor.teacher_parts(model.rollout_buffer, 24)
    with torch.no_grad():
        s_logits, s_means, s_log_std = model.anchor._parts(model.policy, obs)
        rows = hybrid_kl(t_logits, t_means, t_log_std, s_logits, s_means, s_log_std)
        rolled = hybrid_kl(t_logits.roll(1, 0), t_means.roll(1, 0), t_log_std, s_logits, s_means, s_log_std)
    assert float(rows.std()) > 0.05 * float(rows.mean())  # the rows differ, so the check above can fail
    assert float(rolled.mean()) != pytest.approx(direct, rel=1e-2)
    venv.close()
