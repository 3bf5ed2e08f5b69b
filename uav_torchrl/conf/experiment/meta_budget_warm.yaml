# @package _global_
# agent=mlcadrl_warm (the meta-policy cloned from the gain heuristic first) against its meta-training budget (issue 30): 3 seeds to 1000 meta-iterations, checkpoints kept at 100, 300 and 1000.
# python -m uav_torchrl.train -m experiment=meta_budget_warm [hydra/launcher=joblib|basic|submitit_local|submitit_slurm|ray]
defaults:
  - meta_budget
  - override /agent: mlcadrl_warm
  - _self_
logger:
  group: meta_budget_warm
hydra:
  sweep:
    dir: outputs/experiments/meta_budget_warm/${trainer.name}
