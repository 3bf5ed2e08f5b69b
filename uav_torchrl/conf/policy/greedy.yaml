# The paper's AoI-based heuristic (SPEC section 4).
_target_: uav_torchrl.agents.heuristics.greedy_policy
