# @package _global_
# Paper Fig. 3 at the paper's budget (issue 30): CADRL at 3M frames, the off-policy agents (DQN, DDPG, P-DQN, MP-DQN) at 1M, 3 seeds each.
# python -m uav_torchrl.train -m experiment=fig3_paper [hydra/launcher=joblib|basic|submitit_local|submitit_slurm|ray]; python -m uav_torchrl.report outputs/experiments/fig3_paper/paper
defaults:
  - override /budget: paper
existing: continue             # launched again, the study keeps its finished jobs and resumes the interrupted ones
logger:
  group: fig3_paper  # the wandb group of every run of the study
hydra:
  sweep:
    dir: outputs/experiments/fig3_paper/${trainer.name}
  sweeper:
    params:
      agent: cadrl,dqn,ddpg,pdqn,mpdqn
      seed: 0,1,2
