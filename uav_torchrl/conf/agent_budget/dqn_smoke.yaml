# @package _global_
# dqn with trainer=smoke: the off-policy smoke budget.
defaults:
  - offpolicy_smoke
