# @package _global_
# Ablation: CADRL's update rule, TRPO (the paper) against PPO (ClipPPOLoss).
# python -m uav_torchrl.train -m experiment=ablation_loss [budget=reduced|paper|smoke|default] [hydra/launcher=joblib|basic|submitit_local|submitit_slurm|ray]
defaults:
  - override /budget: reduced
existing: continue             # launched again, the study keeps its finished jobs and resumes the interrupted ones
logger:
  group: ablation_loss  # the wandb group of every run of the study
hydra:
  sweep:
    dir: outputs/experiments/ablation_loss/${trainer.name}
  sweeper:
    params:
      agent/loss: trpo,ppo
      seed: 0,1,2
