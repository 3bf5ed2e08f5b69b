# agent/warm_start=planner: clone the planning reference (policy=planner over the gain heuristic)
# before RL: policy distillation. Its lookahead draws from seed + 100_000_000 + 4_100_000_000.
defaults:
  - greedy_gain                # the base policy and the candidates' upload rule, the cloning options
  - _self_
planner:                       # the planner's options (policy=planner's defaults)
  horizon: 10                  # slots simulated per decision
  samples: 4                   # sampled futures per candidate
  targets: 3                   # candidate targets to fly toward
  uploads: 1                   # candidate schedules
  speeds: [8.0, 10.0, 12.0]    # candidate cruising speeds, m/s
seed: ${seed}                  # the run's seed (the teacher's lookahead stream)
