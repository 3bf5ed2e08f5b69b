# @package _global_
# mpdqn alone (trainer=default): the off-policy default budget.
defaults:
  - offpolicy_default
