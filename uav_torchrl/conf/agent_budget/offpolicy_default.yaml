# @package _global_
# The off-policy agents' default budget (agent=dqn|ddpg|pdqn|mpdqn alone): 200k frames, 50k updates, within 15 minutes here.
trainer:
  total_frames: 200000         # 2000 UAV episodes
  frames_per_batch: 1000       # the policy the envs act with is refreshed every 1000 frames (250 updates)
  num_envs: 10                 # a batch is one whole episode of each env
  stagger: false               # a replay buffer mixes the phases of the episodes anyway
  eval_interval: 20            # iterations (20k frames) between evaluations
  checkpoint_interval: 20      # iterations between checkpoints (each holds the replay buffer: docs/model.md gives the size)
