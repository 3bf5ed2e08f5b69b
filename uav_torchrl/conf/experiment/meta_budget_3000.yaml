# @package _global_
# meta_budget's seed 0 continued to 3000 meta-iterations (issue 30): the same job dir, resumed from its 1000-iteration run; checkpoints kept at 100, 300, 1000 and 3000.
# python -m uav_torchrl.train -m experiment=meta_budget_3000 (after experiment=meta_budget; or alone: it then trains seed 0 from the start)
defaults:
  - meta_budget
  - _self_
trainer:
  total_frames: ${uav_mul:${trainer.frames_per_batch},${uav_sum:${agent.inner_steps},1},3000}   # 3000 meta-iterations
  keep_checkpoints: [100, 300, 1000, 3000]
hydra:
  sweeper:
    params:
      seed: 0                  # job 0, seed=0: meta_budget's first job dir, so it resumes that run
