# Clipped PPO (TorchRL ClipPPOLoss) on the same actor and critic.
_target_: uav_torchrl.agents.cadrl.PPOUpdate
_partial_: true
clip_epsilon: 0.2            # ratio clip
entropy_coef: 0.0            # entropy bonus weight
critic_coef: 0.5             # value-loss weight
lr: 3.0e-4                   # Adam learning rate (actor and critic)
epochs: 10                   # passes over the batch per iteration
minibatch_size: 64           # minibatch size
max_grad_norm: 0.5           # gradient clipping
normalize_advantage: true    # standardise advantages per minibatch
