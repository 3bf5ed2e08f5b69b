# The AoI heuristic at its best speed on the default task (docs/results.md: 10 m/s, cruising).
defaults:
  - greedy
  - _self_
speed: 10.0                  # m/s (the speed sweep of docs/results.md on env=uav defaults)
cruise: true                 # never hover: hovering costs more than cruising (SPEC 2)
