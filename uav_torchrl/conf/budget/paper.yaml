# @package _global_
# budget=paper: trainer=paper (with the agent's own specialisation, agent_budget/<agent>_paper.yaml).
defaults:
  - override /trainer: paper
