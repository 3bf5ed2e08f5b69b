# @package _global_
# Ablation: MLCADRL's meta-gradient, second against first order, with 1 and 2 inner steps.
# python -m uav_torchrl.train -m experiment=ablation_maml [budget=reduced|paper|smoke|default] [hydra/launcher=joblib|basic|submitit_local|submitit_slurm|ray]
defaults:
  - override /budget: reduced
  - override /agent: mlcadrl
existing: continue             # launched again, the study keeps its finished jobs and resumes the interrupted ones
logger:
  group: ablation_maml  # the wandb group of every run of the study
hydra:
  sweep:
    dir: outputs/experiments/ablation_maml/${trainer.name}
  sweeper:
    params:
      agent.first_order: false,true
      agent.inner_steps: 1,2
      seed: 0,1,2
