# TorchRL's EGreedyModule, epsilon annealed linearly over collected frames; exploration is _target_(spec, action_key, device, [action_mask_key]) (docs/extending.md).
_target_: uav_torchrl.agents.offpolicy.egreedy
eps_init: 1.0
eps_end: 0.05
annealing_frames: 100000
