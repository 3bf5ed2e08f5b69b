# DQN's loss (agent=dqn): TorchRL's DQNLoss; a loss is _target_(value_network, action_space, delay_value) -> a DQNLoss or subclass (docs/extending.md).
_target_: torchrl.objectives.DQNLoss
double_dqn: true               # double-DQN target (false: the original max over the target network)
loss_function: smooth_l1       # smooth_l1 (Huber) | l2 | l1 on the TD error
