# @package _global_
# Paper Fig. 4: average AoI, energy and cost against the number of SNs, every algorithm (the heuristics are played on each run's episodes).
# python -m uav_torchrl.train -m experiment=fig4_sensors [budget=reduced|paper|smoke|default] [hydra/launcher=joblib|basic|submitit_local|submitit_slurm|ray]
defaults:
  - override /budget: reduced
existing: continue             # launched again, the study keeps its finished jobs and resumes the interrupted ones
logger:
  group: fig4_sensors  # the wandb group of every run of the study
hydra:
  sweep:
    dir: outputs/experiments/fig4_sensors/${trainer.name}
  sweeper:
    params:
      env.n_sensors: 8,12,16,20,24
      agent: cadrl,dqn,ddpg,pdqn
      seed: 0,1,2
