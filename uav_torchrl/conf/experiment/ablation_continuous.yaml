# @package _global_
# Ablation: CADRL's continuous distribution, tanh-normal (within the bounds) against normal (the env clips).
# python -m uav_torchrl.train -m experiment=ablation_continuous [budget=reduced|paper|smoke|default] [hydra/launcher=joblib|basic|submitit_local|submitit_slurm|ray]
defaults:
  - override /budget: reduced
existing: continue             # launched again, the study keeps its finished jobs and resumes the interrupted ones
logger:
  group: ablation_continuous  # the wandb group of every run of the study
hydra:
  sweep:
    dir: outputs/experiments/ablation_continuous/${trainer.name}
  sweeper:
    params:
      agent.actor.continuous: tanh_normal,normal
      seed: 0,1,2
