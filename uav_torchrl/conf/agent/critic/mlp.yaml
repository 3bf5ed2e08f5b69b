# V(s) as an MLP (paper: 2 x 256); a critic is _target_(observation_dim=D) -> nn.Module [*B, D] -> [*B, 1] or a ValueOperator (docs/extending.md).
_target_: uav_torchrl.modules.make_critic
cells: [256, 256]
activation: relu
