# @package _global_
# dqn alone (trainer=default): the off-policy default budget.
defaults:
  - offpolicy_default
