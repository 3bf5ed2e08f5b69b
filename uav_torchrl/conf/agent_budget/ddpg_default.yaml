# @package _global_
# ddpg alone (trainer=default): the off-policy default budget.
defaults:
  - offpolicy_default
