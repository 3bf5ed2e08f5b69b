# The tuned AoI heuristic (10 m/s, cruising) scheduling by expected AoI gain: the SN whose upload
# would take the most off the DC's AoI sum, weighed by the uplink's and DC link's success
# probabilities at the UAV's position (docs/model.md), while it flies to the greedy target.
defaults:
  - greedy_tuned
  - _self_
schedule: gain
