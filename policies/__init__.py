"""The learning stack of gym_uav_formation: the graph MAPPO policy on stable-baselines3 (needs the ``train`` extra).

The only package of the project that imports torch. Its public API:

- :class:`MAPPO` (:mod:`policies.mappo`): SB3's PPO with ValueNorm, the first-epoch ratio check,
  learner threads, a critic warm-up and an actor learning-rate scale;
- :class:`GraphMAPPOPolicy` (:mod:`policies.policy`): the actor-critic policy (voxel CNN, conflict-aware
  graph attention, hybrid primitive + refinement distribution with the env's primitive mask,
  centralized critic);
- :func:`make_formation_vec_env` (:mod:`policies.vec_env`): the PettingZoo-to-SB3 vector env
  (one slot per agent, global state for the critic, absorbing slots for crashed UAVs);
- :func:`load_pretrained` and :func:`load_policy` (:mod:`policies.controllers`): checkpoints as
  controllers with the ``act(observations)`` protocol;
- :func:`export_torchscript` (:mod:`policies.export`): the deterministic actor as a TorchScript file.

Submodules: :mod:`policies.voxel_encoder`, :mod:`policies.graph_attention`,
:mod:`policies.distribution`, :mod:`policies.features`, :mod:`policies.rollout_buffer`,
:mod:`policies.value_norm` and :mod:`policies.imitation` (the DAgger warm start).
"""

from policies.controllers import PolicyController, SB3Controller, load_policy, load_pretrained
from policies.export import export_torchscript
from policies.mappo import MAPPO
from policies.policy import GraphMAPPOPolicy
from policies.vec_env import PettingZooVecEnv, make_formation_vec_env

__all__ = ["MAPPO", "GraphMAPPOPolicy", "PolicyController", "SB3Controller", "PettingZooVecEnv", "export_torchscript",
           "load_policy", "load_pretrained", "make_formation_vec_env"]
