# @package _global_
# dqn with budget=reduced (trainer=reduced): the off-policy reduced budget.
defaults:
  - offpolicy_reduced
