# The planning reference: a rollout lookahead over the gain heuristic on the env's own state.
# At every slot (agents/planner.py), candidate first actions (fly toward
# one of the `targets` SNs the AoI heuristic ranks first, at each of `speeds`) each followed by
# the base policy (the cruising AoI heuristic at `base_speed`, scheduling by `schedule`) for
# `horizon` slots over `samples` sampled futures; the lowest mean cost is played.
_target_: uav_torchrl.agents.planner.planner_policy
horizon: 10                  # slots simulated per decision, in [1, env.horizon]
samples: 4                   # sampled futures per candidate (common to the candidates)
targets: 3                   # candidate targets to fly toward, in [1, env.max_sensors]
uploads: 1                   # candidate schedules (the SNs of highest expected gain), in [1, env.max_sensors]
speeds: [8.0, 10.0, 12.0]    # candidate cruising speeds, m/s, each in (0, env.max_speed]
base_speed: 10.0             # the base policy's cruising speed, m/s
schedule: gain               # the base policy's scheduler: gain (policy=greedy_gain) | target (greedy_tuned)
seed: ${seed}                # the lookahead's stream: seed + 4_100_000_000 (never the evaluated episodes')
