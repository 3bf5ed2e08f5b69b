# The tuned AoI heuristic (10 m/s, cruising) scheduling by expected AoI gain (docs/model.md).
# Each slot it schedules the SN whose upload would take the most off the DC's AoI sum, weighed by
# the uplink's and the DC link's success probabilities at the UAV's position, while it flies to
# the greedy target.
defaults:
  - greedy_tuned
  - _self_
schedule: gain
