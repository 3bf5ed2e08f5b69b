# The shared trunk as an MLP (paper: 3 x 256); a trunk is _target_(in_features=...) -> nn.Module [*B, in_features] -> [*B, width] (docs/extending.md).
_target_: uav_torchrl.modules.make_trunk
cells: [256, 256, 256]
activation: relu
