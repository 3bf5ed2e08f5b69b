# REINFORCE with a learned baseline (TorchRL ReinforceLoss, GAE advantages), by agent/optim=one_pass.
defaults:
  - override /agent/optim@_global_.agent.optim: one_pass   # (the @: agent.optim, not a key under agent.loss)
_target_: torchrl.objectives.ReinforceLoss
loss_critic_type: smooth_l1  # value loss: smooth_l1 | l2 | l1
