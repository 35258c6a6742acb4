"""Learning stack (graph MAPPO) for gym_uav_formation; torch is imported only in this package.

Built so far (issue 6 is in progress):

- :mod:`policies.voxel_encoder`: the voxel CNN (multi-dilation stem, depthwise-separable
  residual stages, squeeze-and-excitation, global pooling);
- :mod:`policies.graph_attention`: the conflict-aware graph attention of eq. 6-7;
- :mod:`policies.distribution`: the hybrid (primitive + refinement) SB3 ``Distribution``;
- :mod:`policies.vec_env`: the PettingZoo-to-SB3 vector env (agents as slots, global state,
  absorbing slots for crashed UAVs, subprocess workers).

Still to come: the actor-critic policy with its centralized critic, the MAPPO algorithm,
training and evaluation scripts, and a pretrained checkpoint.
"""
