# @package _global_
# ddpg with budget=reduced (trainer=reduced): the off-policy reduced budget.
defaults:
  - offpolicy_reduced
