# P-DQN's loss (agent=pdqn, mpdqn; TorchRL has none): PDQNLoss, a TorchRL LossModule; a loss is _target_(parameter_network, q_network, gamma) -> a PDQNLoss or subclass (docs/extending.md).
_target_: uav_torchrl.objectives.pdqn.PDQNLoss
loss_function: smooth_l1       # smooth_l1 (Huber) | l2 on the TD error
