# @package _global_
# Ablation: the cost weights w1:w2 (AoI against energy; the paper 1:10).
# python -m uav_torchrl.train -m experiment=ablation_weights [budget=reduced|paper|smoke|default] [hydra/launcher=joblib|basic|submitit_local|submitit_slurm|ray]
defaults:
  - override /budget: reduced
existing: continue             # launched again, the study keeps its finished jobs and resumes the interrupted ones
logger:
  group: ablation_weights  # the wandb group of every run of the study
hydra:
  sweep:
    dir: outputs/experiments/ablation_weights/${trainer.name}
  sweeper:
    params:
      env.energy_weight: 1.0,10.0,30.0
      seed: 0,1,2
