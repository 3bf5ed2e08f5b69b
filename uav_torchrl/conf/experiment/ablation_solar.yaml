# @package _global_
# Ablation: the solar arrival probability lambda1 (the paper 0.7).
# python -m uav_torchrl.train -m experiment=ablation_solar [budget=reduced|paper|smoke|default] [hydra/launcher=joblib|basic|submitit_local|submitit_slurm|ray]
defaults:
  - override /budget: reduced
existing: continue             # launched again, the study keeps its finished jobs and resumes the interrupted ones
logger:
  group: ablation_solar  # the wandb group of every run of the study
hydra:
  sweep:
    dir: outputs/experiments/ablation_solar/${trainer.name}
  sweeper:
    params:
      env.solar_prob: 0.3,0.5,0.7,0.9
      seed: 0,1,2
