# @package _global_
# pdqn with budget=reduced (trainer=reduced): the off-policy reduced budget.
defaults:
  - offpolicy_reduced
agent:
  parameter_noise:
    annealing_frames: 15000
