# @package _global_
# Paper Fig. 7 at the meta-training budget of issue 30: every pretrained method starts from the checkpoints of 1000 meta-iterations' worth (15M frames), not from a pretraining of its own:
# MLCADRL from meta_budget's iteration_001000.pt, DR-CADRL and TLCADRL's source from meta_budget_cadrl's iteration_007500.pt (15M frames; cadrl_dr across tasks, cadrl on the 20-SN task).
# python -m uav_torchrl.train -m experiment=fig7_budget (after experiment=meta_budget and experiment=meta_budget_cadrl, from the same dir); python -m uav_torchrl.report outputs/experiments/fig7_budget/default
defaults:
  - fig7_task_change
  - override /budget: default  # 1500 episodes a task, as the paper
  - _self_
task_change:
  pretrained:
    mlcadrl: outputs/experiments/meta_budget/default/*_seed={seed}/checkpoints/iteration_001000.pt
    cadrl_dr: outputs/experiments/meta_budget_cadrl/paper/*_agent=cadrl_dr,seed={seed}/checkpoints/iteration_007500.pt
    tlcadrl: outputs/experiments/meta_budget_cadrl/paper/*_agent=cadrl,seed={seed}/checkpoints/iteration_007500.pt
logger:
  group: fig7_budget
hydra:
  sweep:
    dir: outputs/experiments/fig7_budget/${trainer.name}
