# @package _global_
# pdqn at trainer=paper: the off-policy paper budget (1M frames).
defaults:
  - offpolicy_paper
