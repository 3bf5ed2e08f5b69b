# Hover at the DC, never schedule or offload.
_target_: uav_torchrl.agents.heuristics.idle_policy
