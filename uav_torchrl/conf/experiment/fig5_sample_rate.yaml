# @package _global_
# Paper Fig. 5: average AoI, energy and cost against the sampling rate lambda0 at N = 12.
# python -m uav_torchrl.train -m experiment=fig5_sample_rate [budget=reduced|paper|smoke|default] [hydra/launcher=joblib|basic|submitit_local|submitit_slurm|ray]
defaults:
  - override /budget: reduced
env:
  n_sensors: 12
existing: continue             # launched again, the study keeps its finished jobs and resumes the interrupted ones
logger:
  group: fig5_sample_rate  # the wandb group of every run of the study
hydra:
  sweep:
    dir: outputs/experiments/fig5_sample_rate/${trainer.name}
  sweeper:
    params:
      env.sample_rate: 0.02,0.05,0.1,0.2,0.5
      agent: cadrl,dqn,ddpg,pdqn
      seed: 0,1,2
