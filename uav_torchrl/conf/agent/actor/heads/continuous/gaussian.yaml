# Loc and scale of a diagonal Gaussian; a continuous head is _target_(in_features=width, head=ContinuousHead) -> features -> (loc, scale) (docs/extending.md).
_target_: uav_torchrl.modules.GaussianParams
scale: param                 # param (a state-independent log-std, TRPO's) | state (softplus of the features)
init_scale: 1.0              # initial std (pre-tanh for tanh_normal, half-widths for normal)
