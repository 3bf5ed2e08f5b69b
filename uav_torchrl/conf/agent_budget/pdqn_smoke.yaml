# @package _global_
# pdqn with trainer=smoke: the off-policy smoke budget.
defaults:
  - offpolicy_smoke
