"""Does a checkpoint's critic fit its own policy's returns? Explained variance on fresh rollouts.

usage: python policies/pretrained/campaign/critic_diagnostic.py [--checkpoint ZIP] [--rollouts 10] [--keep 8]
       [--learning-rate 1e-4] [--restart] [--keep-head] [--seed 7870]

Flies ``--rollouts`` PPO rollouts of the checkpoint (the campaign's training env: paper-high, full physics,
``n_steps`` 512, two copies, crash penalty 50, the shipped mask) and prints for each, before any fit on it: the
explained variance of the critic's values against the GAE returns, their means, spreads and correlation. After
each rollout the critic alone (state encoder, value MLP and head) is fitted for 5 epochs on the last ``--keep``
rollouts; the policy never changes. ``--restart`` restarts the ValueNorm statistics from the first rollout with
the head rescaled so that its values are unchanged (``ValueNorm.restart``); with ``--keep-head`` the head is left
as it is, so its values shrink with the new spread. A campaign tool; its readings are in ``critic_diagnostic.md``.
"""

from __future__ import annotations

import argparse
import copy
import sys
import time
from pathlib import Path

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.utils import explained_variance

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "examples"))
from train_mappo import Config, make_env  # noqa: E402

from policies.controllers import PRETRAINED  # noqa: E402
from policies.mappo import MAPPO  # noqa: E402


class _NoCallback(BaseCallback):
    def _on_step(self) -> bool:
        return True


def rollout_reading(model: MAPPO, env) -> str:
    t0 = time.time()
    model.policy.set_training_mode(False)
    callback = _NoCallback()
    callback.init_callback(model)
    model.collect_rollouts(env, callback, model.rollout_buffer, n_rollout_steps=model.n_steps)
    buf = model.rollout_buffer
    v, r = buf.values.ravel(), buf.returns.ravel()
    return (f"rollout {time.time() - t0:.0f} s: EV {explained_variance(v, r):.3f}; returns mean {r.mean():.2f} std "
            f"{r.std():.2f}; values mean {v.mean():.2f} std {v.std():.2f}; correlation {np.corrcoef(v, r)[0, 1]:.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", default=str(PRETRAINED))
    ap.add_argument("--rollouts", type=int, default=10)
    ap.add_argument("--keep", type=int, default=8)
    ap.add_argument("--learning-rate", type=float, default=1e-4)
    ap.add_argument("--restart", action="store_true")
    ap.add_argument("--keep-head", action="store_true")
    ap.add_argument("--seed", type=int, default=7870)
    args = ap.parse_args()
    torch.set_num_threads(1)
    cfg = Config(dynamics="pybullet", scenario="paper-high", crash_penalty=50, lambda_s=0.03, n_steps=512,
                 batch_size=512, seed=args.seed, mask_horizon=2.0, mask_open_far_face=True,
                 mask_fallback_tolerance=0.0, mask_fallback_brake=True)
    env = make_env(cfg, seed=cfg.seed)
    model = MAPPO.load(args.checkpoint, env=env, device="cpu", n_steps=512, batch_size=512, seed=cfg.seed)
    model.set_logger(configure(None, []))
    model._last_obs = env.reset()
    model._last_episode_starts = np.ones((env.num_envs,), dtype=bool)
    policy, norm = model.policy, model.policy.value_normalizer
    print("ValueNorm mean, std:", [round(float(x), 2) for x in norm.stats()], flush=True)
    opt = torch.optim.Adam(model.critic_parameters(), lr=args.learning_rate)
    data: list[list] = []
    for i in range(args.rollouts):
        print(rollout_reading(model, env), flush=True)
        buf = model.rollout_buffer
        if args.restart and i == 0:
            norm.restart(torch.as_tensor(buf.returns), head=None if args.keep_head else policy.value_net)
            print("ValueNorm restarted:", [round(float(x), 2) for x in norm.stats()], flush=True)
        data = (data + [[copy.deepcopy(b) for b in buf.get(512)]])[-args.keep:]
        mean, std = (float(x) for x in norm.stats())
        batches = [b for d in data for b in d]
        policy.normalized_values = True
        try:
            for _ in range(5):
                losses = []
                for j in np.random.default_rng(i).permutation(len(batches)):
                    b = batches[j]
                    loss = torch.nn.functional.mse_loss(policy.predict_values(b.observations).flatten(),
                                                        (b.returns - mean) / std)
                    opt.zero_grad()
                    loss.backward()
                    opt.step()
                    losses.append(loss.item())
        finally:
            policy.normalized_values = False
        print(f"  critic fitted on {len(data)} rollouts: RMSE {np.sqrt(np.mean(losses)) * std:.1f}", flush=True)
    env.close()


if __name__ == "__main__":
    main()
