# @package _global_
# Ablation: CADRL's discrete head, joint (the paper: one softmax over 2 (N + 1)) against factorised (one per action).
# python -m uav_torchrl.train -m experiment=ablation_discrete_head [budget=reduced|paper|smoke|default] [hydra/launcher=joblib|basic|submitit_local|submitit_slurm|ray]
defaults:
  - override /budget: reduced
agent:
  actor:
    schedule_head: linear      # both with the paper's linear schedule scores
existing: continue             # launched again, the study keeps its finished jobs and resumes the interrupted ones
logger:
  group: ablation_discrete_head  # the wandb group of every run of the study
hydra:
  sweep:
    dir: outputs/experiments/ablation_discrete_head/${trainer.name}
  sweeper:
    params:
      agent.actor.discrete_head: joint,factorized
      seed: 0,1,2
