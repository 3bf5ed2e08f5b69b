# @package _global_
# budget=default: trainer=default (with the agent's own specialisation, agent_budget/<agent>_default.yaml).
defaults:
  - override /trainer: default
