# @package _global_
# MLCADRL's meta-test against its meta-training budget (issue 30): 3 seeds to 1000 meta-iterations, checkpoints kept at 100, 300 and 1000.
# python -m uav_torchrl.train -m experiment=meta_budget [hydra/launcher=joblib|basic|submitit_local|submitit_slurm|ray]; then python -m uav_torchrl.meta_test checkpoint=<job>/checkpoints/iteration_<n>.pt for each kept checkpoint (docs/experiments.md, "Long runs")
defaults:
  - override /budget: default
  - override /agent: mlcadrl
existing: continue             # launched again, the study keeps its finished jobs and resumes the interrupted ones (exact: the checkpoints carry every random state)
logger:
  group: meta_budget           # the wandb group of every run of the study
trainer:
  total_frames: ${uav_mul:${trainer.frames_per_batch},${uav_sum:${agent.inner_steps},1},1000}   # 1000 meta-iterations (the paper's L_meta is 10000)
  keep_checkpoints: [100, 300, 1000]   # the budget curve's points (checkpoints/iteration_<n>.pt)
  eval_interval: 50            # meta-iterations between evaluations (adaptation on the held-out tasks)
  checkpoint_interval: 10      # a killed job loses at most 10 meta-iterations
hydra:
  sweep:
    dir: outputs/experiments/meta_budget/${trainer.name}
  sweeper:
    params:
      seed: 0,1,2
