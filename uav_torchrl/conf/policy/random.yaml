# Uniform random actions over the action box and the existing sensors.
_target_: uav_torchrl.agents.heuristics.random_policy
seed: ${seed}                # the policy's own generator
