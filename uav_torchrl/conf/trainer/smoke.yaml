# Tiny budget for tests, CI and docs (seconds).
total_frames: 4000
frames_per_batch: 1000
num_envs: 10
stagger: false
compile_policy: false
eval_interval: 2
eval_episodes: 4
checkpoint_interval: 1
progress: false
eval_at_start: false          # also evaluate the policy before training (a row at frames 0)
