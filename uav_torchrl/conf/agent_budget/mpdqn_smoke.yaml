# @package _global_
# mpdqn with trainer=smoke: the off-policy smoke budget.
defaults:
  - offpolicy_smoke
