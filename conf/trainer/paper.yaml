# The paper's budget: E = 30000 episodes of T = 100 slots (Table II).
total_frames: 3000000
frames_per_batch: 2000
num_envs: 100                # a batch is 20 slots of 100 episodes (each spans 5 batches)
eval_interval: 50
eval_episodes: 100
checkpoint_interval: 50
progress: true
