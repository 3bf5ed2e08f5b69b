# The replay buffer and update schedule of the off-policy agents (dqn, ddpg, pdqn, mpdqn).
buffer_size: 100000          # transitions kept (LazyTensorStorage on the agent's device; the checkpoint holds them)
batch_size: 128              # transitions per gradient update
warmup_frames: 10000         # collected frames before the first update
utd_ratio: 0.25              # gradient updates per collected frame (one every 4 frames: 50k at the default 200k frames)
reward_scale: 0.01           # rewards are stored x this (about -0.1 a slot instead of -10: Q-values of a few units)
n_steps: 5                   # n-step transitions (TorchRL MultiStep): up to 5 discounted rewards, then the observation after them
