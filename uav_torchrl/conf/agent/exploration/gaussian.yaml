# TorchRL's AdditiveGaussianModule on the relaxed vector (in [-1, 1]), its scale annealed linearly over collected frames (docs/extending.md).
_target_: uav_torchrl.agents.offpolicy.gaussian
eps_init: 1.0
eps_end: 0.1
annealing_frames: 100000
