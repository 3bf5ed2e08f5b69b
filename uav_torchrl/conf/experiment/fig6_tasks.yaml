# @package _global_
# Paper Fig. 6: MLCADRL with I tasks per meta-iteration: the adapted cost and the meta-training time.
# python -m uav_torchrl.train -m experiment=fig6_tasks [budget=reduced|paper|smoke|default] [hydra/launcher=joblib|basic|submitit_local|submitit_slurm|ray]
defaults:
  - override /budget: reduced
  - override /agent: mlcadrl
existing: continue             # launched again, the study keeps its finished jobs and resumes the interrupted ones
logger:
  group: fig6_tasks  # the wandb group of every run of the study
hydra:
  sweep:
    dir: outputs/experiments/fig6_tasks/${trainer.name}
  sweeper:
    params:
      agent.tasks_per_iteration: 5,10,15,20
      seed: 0,1,2
