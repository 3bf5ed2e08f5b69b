# @package _global_
# Fig. 3's PPO row at the paper's budget (issue 30): CADRL's actor and critic with TorchRL's ClipPPOLoss, 3M frames, 3 seeds.
# python -m uav_torchrl.train -m experiment=fig3_paper_ppo; python -m uav_torchrl.report outputs/experiments/fig3_paper_ppo/paper
defaults:
  - override /budget: paper
  - override /agent/loss: ppo
existing: continue
logger:
  group: fig3_paper_ppo
hydra:
  sweep:
    dir: outputs/experiments/fig3_paper_ppo/${trainer.name}
  sweeper:
    params:
      seed: 0,1,2
