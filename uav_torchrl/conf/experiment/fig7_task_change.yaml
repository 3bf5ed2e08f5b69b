# @package _global_
# Paper Fig. 7: the task change; every method's start from its pretraining, a switch of task at task_change.episodes (uav_torchrl/experiments/task_change.py).
# python -m uav_torchrl.train -m experiment=fig7_task_change [budget=reduced|smoke|default|paper] [hydra/launcher=joblib|basic|submitit_local|submitit_slurm|ray]
# python -m uav_torchrl.report outputs/experiments/fig7_task_change/<budget>
defaults:
  - override /budget: reduced
job: uav_torchrl.experiments.task_change.job   # a job is a chain of runs (pretraining, two fine-tuning phases), not one training run
existing: continue             # launched again, the study keeps its finished jobs and resumes the interrupted runs
compare_baselines: false       # each job plays the heuristics on its own evaluation episodes (task_change.json)
compare_planner: true         # ... and the planning reference (policy=planner's defaults) beside them
task_change:
  method: cadrl                # mlcadrl | tlcadrl | cadrl | cadrl_dr (the study sweeps all four)
  tasks:                       # the task before the switch, and the one after (env overrides; padded to 20 SNs, layouts outside the meta-training stream)
    - [env.n_sensors=16, env.max_sensors=20, env.task_seed=101]
    - [env.n_sensors=12, env.max_sensors=20, env.task_seed=102]
  adapt_steps: 2               # MLCADRL's inner steps on a new task (K = 5 trajectories each)
  overrides: []                # config overrides for every run of a job (pretraining and fine-tuning)
  pretrained:                  # a checkpoint a method starts from instead of its own pretraining (null: pretrain): a path or glob relative to the launch dir, {seed} the job's seed (experiment=fig7_budget)
    mlcadrl: null
    tlcadrl: null
    cadrl_dr: null
  budgets:                     # per budget (trainer preset): episodes per task, MLCADRL's meta-iterations (DR-CADRL: as many frames), TLCADRL's source frames
    smoke: {episodes: 30, meta_iterations: 2, source_frames: 4000}
    reduced: {episodes: 300, meta_iterations: 30, source_frames: 60000}
    default: {episodes: 1500, meta_iterations: 300, source_frames: 300000}
    paper: {episodes: 1500, meta_iterations: 10000, source_frames: 3000000}
  episodes: ${task_change.budgets.${trainer.name}.episodes}                  # episodes per task (the switch is at this episode)
  meta_iterations: ${task_change.budgets.${trainer.name}.meta_iterations}
  source_frames: ${task_change.budgets.${trainer.name}.source_frames}
logger:
  group: fig7_task_change
hydra:
  job:
    config:
      override_dirname:
        exclude_keys: ${uav_dirname_excludes:task_change.overrides}   # a job's folder: its method and seed
  sweep:
    dir: outputs/experiments/fig7_task_change/${trainer.name}
  sweeper:
    params:
      task_change.method: mlcadrl,tlcadrl,cadrl,cadrl_dr
      seed: 0,1,2
