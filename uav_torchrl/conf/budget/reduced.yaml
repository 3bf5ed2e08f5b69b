# @package _global_
# budget=reduced: trainer=reduced (with the agent's own specialisation, agent_budget/<agent>_reduced.yaml).
defaults:
  - override /trainer: reduced
