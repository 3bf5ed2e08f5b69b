# MLCADRL whose meta-policy starts as a clone of the AoI heuristic scheduling by gain (issue 21).
# agent=mlcadrl with the warm start of agent=cadrl_warm, its demonstrations on training tasks.
defaults:
  - mlcadrl
  - warm_start: greedy_gain
  - _self_
