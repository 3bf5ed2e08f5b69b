# @package _global_
# mpdqn at trainer=paper: the off-policy paper budget (1M frames).
defaults:
  - offpolicy_paper
