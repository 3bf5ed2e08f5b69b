# Advantage actor-critic (TorchRL A2CLoss) with GAE advantages, by agent/optim=one_pass.
defaults:
  - override /agent/optim@_global_.agent.optim: one_pass   # (the @: agent.optim, not a key under agent.loss)
_target_: torchrl.objectives.A2CLoss
entropy_bonus: true          # add an entropy bonus to the loss
entropy_coeff: 0.01          # its weight (TorchRL's default)
critic_coeff: 0.5            # value-loss weight
loss_critic_type: smooth_l1  # value loss: smooth_l1 | l2 | l1
