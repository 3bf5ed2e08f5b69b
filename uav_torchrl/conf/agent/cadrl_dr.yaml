# Domain-randomised CADRL (our addition, the control the paper lacks): CADRL across MLCADRL's task distribution.
defaults:
  - cadrl
  - _self_
tasks:                         # every training episode plays a task drawn from these (as agent=mlcadrl's tasks)
  n_min: 10                    # fewest sensors of a task
  n_max: 20                    # most sensors of a task (<= env.max_sensors, or env.n_sensors when that is null)
  sample_rate_range: null      # [low, high] to draw lambda0 per task; null = env.sample_rate
  solar_prob_range: null       # [low, high] to draw lambda1 per task; null = env.solar_prob
  seed: 0                      # the task stream
