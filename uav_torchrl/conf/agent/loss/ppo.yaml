# Clipped PPO (TorchRL ClipPPOLoss) on the same actor and critic, by agent/optim (adam: 10 epochs of minibatches of 64).
_target_: torchrl.objectives.ClipPPOLoss
clip_epsilon: 0.2            # ratio clip
entropy_bonus: false         # add an entropy bonus to the loss
entropy_coeff: 0.01          # its weight (with entropy_bonus: true)
critic_coeff: 0.5            # value-loss weight
loss_critic_type: smooth_l1  # value loss: smooth_l1 | l2 | l1
normalize_advantage: true    # standardise advantages per minibatch
