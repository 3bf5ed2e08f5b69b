# @package _global_
# The off-policy agents' reduced budget (agent=dqn|ddpg|pdqn|mpdqn budget=reduced): 25k frames, 2k updates (about 2 minutes each here).
trainer:
  total_frames: 25000          # 250 UAV episodes: far short of what these agents need (docs/results.md)
  frames_per_batch: 1000       # the policy the envs act with is refreshed every 1000 frames
  num_envs: 10                 # a batch is one whole episode of each env
  stagger: false               # a replay buffer mixes the phases of the episodes anyway
  eval_interval: 5             # iterations (5k frames) between evaluations
  checkpoint_interval: 5       # each checkpoint holds the replay buffer
agent:
  replay:
    warmup_frames: 5000        # then 0.1 updates a frame (2000 in all), for make figures' time
    utd_ratio: 0.1
  exploration:
    annealing_frames: 15000    # epsilon / the noise reach their end values at 15k frames
