# P-DQN's Gaussian noise on the pairs' parameters (in [-1, 1]), its scale annealed linearly over collected frames (docs/extending.md).
_target_: uav_torchrl.agents.offpolicy.gaussian
eps_init: 0.5
eps_end: 0.05
annealing_frames: 100000
