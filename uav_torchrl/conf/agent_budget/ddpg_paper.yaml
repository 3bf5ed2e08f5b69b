# @package _global_
# ddpg at trainer=paper: the off-policy paper budget (1M frames).
defaults:
  - offpolicy_paper
