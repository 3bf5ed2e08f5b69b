# @package _global_
# Validation: DQN on Acrobot-v1 with the RL Zoo's DQN settings and budget (100k steps; its trained agent -72.1 ± 6.4), 3 seeds.
# python -m uav_torchrl.train -m experiment=validate_dqn_acrobot; python -m uav_torchrl.report outputs/experiments/validate_dqn_acrobot/validation
defaults:
  - override /env: gym
  - override /agent: dqn
  - override /agent/target: hard
env:
  id: Acrobot-v1
agent:
  q_cells: [256, 256]          # the Zoo's net_arch
  gamma: 0.99
  lr: 6.3e-4
  loss:
    double_dqn: false          # SB3's DQN
    loss_function: smooth_l1
  exploration:
    eps_init: 1.0
    eps_end: 0.1
    annealing_frames: 12000    # exploration_fraction 0.12 of 100k
  target:
    value_network_update_interval: 249   # a copy every 250 updates (TorchRL copies on the step after the interval): the Zoo's 250 env steps at one update a step
  replay:
    buffer_size: 50000
    batch_size: 128
    warmup_frames: 128         # the Zoo learns from the start: one batch
    utd_ratio: 1.0             # train_freq 4 with gradient_steps -1: one update a step
    reward_scale: 1.0
    n_steps: 1
trainer:
  name: validation
  total_frames: 100000
  frames_per_batch: 100        # the collection policy refreshed every 100 steps (the Zoo: every 4)
  num_envs: 1
  stagger: false
  compile_policy: false
  eval_interval: 100           # iterations (10k frames) between evaluations
  eval_episodes: 10
  checkpoint_interval: 100
  progress: false
compare_baselines: false
existing: continue
logger:
  group: validate_dqn_acrobot
hydra:
  sweep:
    dir: outputs/experiments/validate_dqn_acrobot/${trainer.name}
  sweeper:
    params:
      seed: 0,1,2
