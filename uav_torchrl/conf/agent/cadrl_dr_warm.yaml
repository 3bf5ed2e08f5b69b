# Domain-randomised CADRL warm-started from the AoI heuristic scheduling by gain (issue 21).
# agent=cadrl_dr's task distribution and the warm start of agent=cadrl_warm (its demonstrations play tasks of that distribution,
# new ones every round).
defaults:
  - cadrl_dr
  - warm_start: greedy_gain
  - _self_
