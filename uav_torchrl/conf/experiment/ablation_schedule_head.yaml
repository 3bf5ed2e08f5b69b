# @package _global_
# Ablation: CADRL's schedule head, linear (the paper) against per-sensor scores (one MLP shared by the SNs).
# python -m uav_torchrl.train -m experiment=ablation_schedule_head [budget=reduced|paper|smoke|default] [hydra/launcher=joblib|basic|submitit_local|submitit_slurm|ray]
defaults:
  - override /budget: reduced
existing: continue             # launched again, the study keeps its finished jobs and resumes the interrupted ones
logger:
  group: ablation_schedule_head  # the wandb group of every run of the study
hydra:
  sweep:
    dir: outputs/experiments/ablation_schedule_head/${trainer.name}
  sweeper:
    params:
      agent.actor.schedule_head: linear,per_sensor
      seed: 0,1,2
