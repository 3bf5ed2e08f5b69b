# @package _global_
# Validation: P-DQN and MP-DQN on the Platform domain (uav_torchrl/Platform-v0, solved: return 1.0; MP-DQN 0.987 in Bester et al. 2019 after 80k episodes) with Bester et al.'s networks, rates and replay, 3 seeds each (their budget is 80k episodes; no OU noise, inverting gradients or their parameter-network init here: tanh outputs and Gaussian noise).
# python -m uav_torchrl.train -m experiment=validate_pdqn_platform; python -m uav_torchrl.report outputs/experiments/validate_pdqn_platform/validation
defaults:
  - override /env: gym
  - override /agent: pdqn
env:
  id: uav_torchrl/Platform-v0
agent:
  parameter_cells: [128]       # Bester et al.'s Platform networks
  q_cells: [128]
  gamma: 0.9
  loss:
    loss_function: l2
  q_lr: 1.0e-3
  parameter_lr: 1.0e-4
  exploration:                 # epsilon 1 -> 0.01 over their first 1000 episodes (about 5000 actions)
    eps_init: 1.0
    eps_end: 0.01
    annealing_frames: 5000
  parameter_noise:
    eps_init: 0.1
    eps_end: 0.01
    annealing_frames: 5000
  target:
    tau: 0.01                  # one rate for both networks (theirs: 0.1 for Q, 0.001 for the parameters)
  replay:
    buffer_size: 10000
    batch_size: 128
    warmup_frames: 500
    utd_ratio: 1.0             # one update per action
    reward_scale: 1.0
    n_steps: 1
trainer:
  name: validation
  total_frames: 20000          # about 3000 episodes (MP-DQN returned 0.997-1.0 at 5000 actions on seeds 0-2)
  frames_per_batch: 100
  num_envs: 1
  stagger: false
  compile_policy: false
  eval_interval: 50            # iterations (5000 actions) between evaluations
  eval_episodes: 50
  checkpoint_interval: 50
  progress: false
compare_baselines: false
existing: continue
logger:
  group: validate_pdqn_platform
hydra:
  sweep:
    dir: outputs/experiments/validate_pdqn_platform/${trainer.name}
  sweeper:
    params:
      agent: pdqn,mpdqn
      seed: 0,1,2
