# @package _global_
# ddpg with trainer=smoke: the off-policy smoke budget.
defaults:
  - offpolicy_smoke
