# The paper's budget: E = 30000 episodes of T = 100 slots (Table II).
total_frames: 3000000
frames_per_batch: 2000
num_envs: 20                 # envs collecting in parallel: a batch is 20 whole episodes
stagger: false               # true spreads episodes over the horizon when a batch holds part of each
eval_interval: 50
eval_episodes: 100
checkpoint_interval: 50
progress: true
