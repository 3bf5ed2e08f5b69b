# @package _global_
# CADRL and domain-randomised CADRL trained on as many frames as meta_budget's MLCADRL (issue 30): 15M frames (1000 meta-iterations x 2 phases x 7500), checkpoints kept at 1.5M, 4.5M and 15M frames (100, 300 and 1000 meta-iterations' worth), 3 seeds each.
# python -m uav_torchrl.train -m experiment=meta_budget_cadrl [hydra/launcher=joblib|basic|submitit_local|submitit_slurm|ray]
defaults:
  - override /budget: paper    # the paper's trainer: 100 envs, 2000-frame batches
existing: continue
logger:
  group: meta_budget_cadrl
trainer:
  total_frames: 15000000       # as many frames as 1000 MLCADRL meta-iterations
  keep_checkpoints: [750, 2250, 7500]   # 1.5M, 4.5M and 15M frames: the frames of MLCADRL's 100, 300 and 1000 meta-iterations
  eval_interval: 250
  checkpoint_interval: 50
hydra:
  sweep:
    dir: outputs/experiments/meta_budget_cadrl/${trainer.name}
  sweeper:
    params:
      agent: cadrl,cadrl_dr
      seed: 0,1,2
