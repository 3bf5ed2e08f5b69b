# @package _global_
# The off-policy agents' smoke budget (agent=dqn|ddpg|pdqn|mpdqn trainer=smoke): learning starts after one batch.
agent:
  replay:
    warmup_frames: 1000        # the smoke trainer's 4000 frames would never reach the default 10000
