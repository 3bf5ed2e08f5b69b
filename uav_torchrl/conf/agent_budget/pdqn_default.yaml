# @package _global_
# pdqn alone (trainer=default): the off-policy default budget.
defaults:
  - offpolicy_default
