# PPO with an adaptive KL penalty (TorchRL KLPENPPOLoss; Schulman et al. 2017, sec. 4), by agent/optim (adam).
_target_: torchrl.objectives.KLPENPPOLoss
dtarg: 0.01                  # target KL(old || new) a minibatch
beta: 1.0                    # initial penalty weight
increment: 2.0               # beta *= increment when KL > 1.5 dtarg
decrement: 0.5               # beta *= decrement when KL < dtarg / 1.5
entropy_bonus: false         # add an entropy bonus to the loss
entropy_coeff: 0.01          # its weight (with entropy_bonus: true)
critic_coeff: 0.5            # value-loss weight
loss_critic_type: smooth_l1  # value loss: smooth_l1 | l2 | l1
normalize_advantage: true    # standardise advantages per minibatch
