# The AoI-based heuristic (SPEC section 4); the defaults are the paper's (full speed, hovering when idle).
_target_: uav_torchrl.agents.heuristics.greedy_policy
speed: null                  # flight speed in m/s, (0, env.max_speed]; null = env.max_speed (the paper's)
cruise: false                # true: keep flying at `speed` (circle the target) instead of slowing down and hovering
schedule: target             # target (the paper's: schedule the SN flown to) | gain (the SN whose upload gains the most AoI in expectation)
