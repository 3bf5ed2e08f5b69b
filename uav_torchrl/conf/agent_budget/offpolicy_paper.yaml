# @package _global_
# The off-policy agents' budget at trainer=paper (budget=paper): 1M frames, the largest that fits here (issue 30; about 35 min a job alone), not the paper's 3M.
trainer:
  total_frames: 1000000        # 10000 UAV episodes
  frames_per_batch: 1000       # the policy the envs act with is refreshed every 1000 frames (250 updates)
  num_envs: 10                 # a batch is one whole episode of each env
  stagger: false               # a replay buffer mixes the phases of the episodes anyway
  eval_interval: 100           # iterations (100k frames) between evaluations
  checkpoint_interval: 50      # iterations between checkpoints (each holds the replay buffer: docs/model.md gives the size)
