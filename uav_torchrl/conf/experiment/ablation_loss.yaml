# @package _global_
# Ablation: CADRL's update, TRPO (the paper) against TorchRL's losses on the same actor and critic: PPO (ClipPPOLoss), KL-penalty PPO (KLPENPPOLoss), A2C (A2CLoss), REINFORCE (ReinforceLoss); the heuristics and the planner on each run's episodes.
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
      agent/loss: trpo,ppo,kl_ppo,a2c,reinforce
      seed: 0,1,2
