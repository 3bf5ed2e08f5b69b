# CADRL distilled from the planning reference, then TRPO (beyond the paper; issue 21).
# agent=cadrl_warm with agent/warm_start=planner on twice the demonstrations, fitted three times
# as long (the planner's moves vary more than the heuristic's: docs/results.md).
defaults:
  - cadrl
  - warm_start: planner
  - _self_
warm_start:
  episodes: 400                # planner demonstrations (about 150 s here)
  epochs: 30                   # Adam passes over them
