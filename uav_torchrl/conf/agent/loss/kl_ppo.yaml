# PPO with an adaptive KL penalty (TorchRL KLPENPPOLoss; Schulman et al. 2017, sec. 4), by agent/optim (adam).
_target_: torchrl.objectives.KLPENPPOLoss
dtarg: 0.01                  # target KL(old || new) an iteration (the mean over its last epoch)
beta: 1.0                    # initial penalty weight
increment: 2.0               # beta *= increment when that KL > 1.5 dtarg (once an iteration: docs/torchrl_compat.md, 5)
decrement: 0.5               # beta *= decrement when that KL < dtarg / 1.5
entropy_bonus: false         # add an entropy bonus to the loss
entropy_coeff: 0.01          # its weight (with entropy_bonus: true)
critic_coeff: 0.5            # value-loss weight
loss_critic_type: smooth_l1  # value loss: smooth_l1 | l2 | l1
normalize_advantage: true    # standardise advantages per minibatch
