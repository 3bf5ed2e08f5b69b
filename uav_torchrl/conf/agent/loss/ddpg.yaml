# DDPG's loss (agent=ddpg): TorchRL's DDPGLoss; a loss is _target_(actor_network, value_network, delay_actor, delay_value) -> a DDPGLoss or subclass (docs/extending.md).
_target_: torchrl.objectives.DDPGLoss
loss_function: l2              # l2 (TorchRL's default) | smooth_l1 | l1 on the critic's TD error
