"""RLlib PPO (new API stack) on FormationTracking-v0 with the graph MAPPO RLModule: MAPPO's settings.

:func:`ppo_config` is what ``examples/train_rllib.py``, the tests and ``benchmarks/bench_rllib.py``
build. MAPPO on RLlib: one shared RLModule for every UAV (``policy_mapping_fn`` maps every agent
to :data:`MODULE_ID`), a centralized value head over the ``state`` observation entry, and PPO with
the SB3 trainer's defaults (:data:`policies.mappo.PAPER_DEFAULTS`). Choices, and why:

- ``normalize_actions=False``, ``clip_actions=False``: RLlib would otherwise squash the flat
  ``[k, u]`` action from [-1, 1] into the Box; the env wrapper rounds ``k`` and clips ``u`` itself.
- ``learner_class``: :class:`policies.rllib.learner.MAPPOTorchLearner`, PPO's learner with MAPPO's
  ValueNorm (RLlib has none; without it the value loss on raw returns swamps the policy loss).
- ``use_kl_loss=False``: MAPPO uses the clipped surrogate alone (the SB3 trainer too).
- ``vf_clip_param=inf``: RLlib clamps the squared value error at ``vf_clip_param`` (default 10),
  which would stop the critic learning returns of order -100 per UAV; SB3 does not clip values.
- ``count_steps_by="agent_steps"``: batch sizes and the step counters are agent-steps, the unit
  of the SB3 trainer and of the paper's 2 x 10^6.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Optional

from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
from ray.rllib.core.rl_module.rl_module import RLModuleSpec

from policies.mappo import PAPER_DEFAULTS
from policies.rllib.env import ENV_ID, register
from policies.rllib.learner import MAPPOTorchLearner
from policies.rllib.module import GraphMAPPORLModule

__all__ = ["MODULE_ID", "ppo_config", "module_spec", "restore"]

MODULE_ID = "shared_policy"


def _shared(agent_id: Any, episode: Any = None, **kwargs: Any) -> str:
    return MODULE_ID


def module_spec(policy_kwargs: Optional[dict] = None) -> MultiRLModuleSpec:
    """One :class:`GraphMAPPORLModule` under :data:`MODULE_ID` (``policy_kwargs`` for :class:`GraphMAPPOPolicy`)."""
    spec = RLModuleSpec(module_class=GraphMAPPORLModule, model_config={"policy_kwargs": dict(policy_kwargs or {})})
    return MultiRLModuleSpec(rl_module_specs={MODULE_ID: spec})


def ppo_config(env_config: dict, *, num_env_runners: int = 0, rollout_fragment_length: int = 128,
               train_batch_size: int = 1536, minibatch_size: int = 256, num_epochs: int = 5,
               lr: float = PAPER_DEFAULTS["learning_rate"], entropy_coeff: float = PAPER_DEFAULTS["ent_coef"],
               policy_kwargs: Optional[dict] = None, seed: Optional[int] = 0) -> PPOConfig:
    """The PPO config; ``train_batch_size`` and ``minibatch_size`` in agent-steps.

    ``num_env_runners=0`` samples in the local process (the learner's); ``k > 0`` starts ``k`` Ray
    actors that sample in parallel while the learner (local) updates.
    """
    register()
    return (
        PPOConfig()
        .environment(ENV_ID, env_config=dict(env_config), normalize_actions=False, clip_actions=False)
        .env_runners(num_env_runners=num_env_runners, num_envs_per_env_runner=1,
                     rollout_fragment_length=rollout_fragment_length, num_cpus_per_env_runner=1)
        .multi_agent(policies={MODULE_ID}, policy_mapping_fn=_shared, count_steps_by="agent_steps")
        .rl_module(rl_module_spec=module_spec(policy_kwargs))
        .training(lr=lr, gamma=PAPER_DEFAULTS["gamma"], lambda_=PAPER_DEFAULTS["gae_lambda"],
                  clip_param=PAPER_DEFAULTS["clip_range"], vf_clip_param=math.inf, use_kl_loss=False,
                  entropy_coeff=entropy_coeff, vf_loss_coeff=PAPER_DEFAULTS["vf_coef"],
                  grad_clip=PAPER_DEFAULTS["max_grad_norm"], num_epochs=num_epochs, minibatch_size=minibatch_size,
                  train_batch_size_per_learner=train_batch_size, learner_class=MAPPOTorchLearner)
        .learners(num_learners=0)
        .debugging(seed=seed)
    )


def restore(algo, path: str) -> None:
    """``algo.restore_from_path(path)``, then the restored weights pushed to the remote env runners.

    Resuming the 2-runner run of ``train_rllib.py`` (2026-12-18) with ``restore_from_path`` alone,
    the first iteration sampled like a fresh policy (episodes of 54 steps, -11k per UAV, against
    180 steps and -2.5k with this sync); the explicit sync makes the runners' weights the learner's,
    whatever the checkpoint's env-runner state holds. (A 1-runner test checkpoint restored right
    without it, so the cause is not pinned down.)
    """
    algo.restore_from_path(str(Path(path).resolve()))
    algo.env_runner_group.sync_weights(from_worker_or_learner_group=algo.learner_group, inference_only=True)
