# @package _global_
# Paper Fig. 3: the learning curves of CADRL and the learned baselines on the default task (N = 20).
# python -m uav_torchrl.train -m experiment=fig3_convergence [budget=reduced|paper|smoke|default] [hydra/launcher=joblib|basic|submitit_local|submitit_slurm|ray]
defaults:
  - override /budget: reduced
existing: continue             # launched again, the study keeps its finished jobs and resumes the interrupted ones
logger:
  group: fig3_convergence  # the wandb group of every run of the study
hydra:
  sweep:
    dir: outputs/experiments/fig3_convergence/${trainer.name}
  sweeper:
    params:
      agent: cadrl,dqn,ddpg,pdqn
      seed: 0,1,2
