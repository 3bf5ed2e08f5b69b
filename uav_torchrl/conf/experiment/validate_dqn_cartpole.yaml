# @package _global_
# Validation: DQN on CartPole-v1 with the RL Zoo's DQN settings and budget (50k steps; published 500 ± 0), 3 seeds.
# python -m uav_torchrl.train -m experiment=validate_dqn_cartpole; python -m uav_torchrl.report outputs/experiments/validate_dqn_cartpole/validation
defaults:
  - override /env: gym
  - override /agent: dqn
  - override /agent/target: hard
env:
  id: CartPole-v1
  vectorize: sync              # gymnasium's SyncVectorEnv in one GymWrapper (docs/benchmarks.md, "Off-policy training speed")
agent:
  q_cells: [256, 256]          # the Zoo's net_arch
  gamma: 0.99
  lr: 2.3e-3
  loss:
    double_dqn: false          # SB3's DQN
    loss_function: smooth_l1
  exploration:
    eps_init: 1.0
    eps_end: 0.04
    annealing_frames: 8000     # exploration_fraction 0.16 of 50k
  target:
    value_network_update_interval: 128   # a copy every 129 updates (TorchRL copies on the step after the interval); the Zoo syncs once per block of 128 (every 10 env steps, between blocks)
  replay:
    buffer_size: 100000
    batch_size: 64
    warmup_frames: 1000
    utd_ratio: 0.5             # 128 gradient steps every 256 env steps
    reward_scale: 1.0
    n_steps: 1
trainer:
  name: validation
  total_frames: 50176          # the Zoo's 50k steps in whole batches (196 of 256 frames)
  frames_per_batch: 256        # the Zoo's train_freq
  num_envs: 4                  # the Zoo: 1
  stagger: false
  compile_policy: false
  compile_update: true         # torch.compile DQNLoss: 1.1 against 1.9 ms an update (its effect on learning: docs/results.md, section 13)
  eval_interval: 20            # iterations (5120 frames) between evaluations
  eval_episodes: 10
  checkpoint_interval: 20
  progress: false
compare_baselines: false
existing: continue
logger:
  group: validate_dqn_cartpole
hydra:
  sweep:
    dir: outputs/experiments/validate_dqn_cartpole/${trainer.name}
  sweeper:
    params:
      seed: 0,1,2
