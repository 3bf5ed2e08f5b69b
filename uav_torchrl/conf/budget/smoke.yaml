# @package _global_
# budget=smoke: trainer=smoke (with the agent's own specialisation, agent_budget/<agent>_smoke.yaml).
defaults:
  - override /trainer: smoke
