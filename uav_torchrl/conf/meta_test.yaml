# python -m uav_torchrl.meta_test checkpoint=RUN_DIR [meta_test.steps=5] [meta_test.count=10] ...
defaults:
  - override hydra/job_logging: uav
  - _self_

checkpoint: null             # a train run's dir (or its checkpoints/last.pt): MLCADRL, or CADRL / cadrl_dr (its actor adapts the same way); null: only the table of meta_test.compare
seed: 0                      # the evaluation episodes' seed, in [0, 1e9) (adaptation: seed + 3e9 + 1000 r + k, docs/model.md "Random streams")
device: cpu                  # where envs and networks live

meta_test:
  steps: 5                   # k_max: adapt with k = 0..k_max inner steps
  count: null                # held-out tasks; null = the agent's test_tasks.count (CADRL: 10)
  seed: null                 # their stream; null = the agent's test_tasks.seed (CADRL: 1000)
  n_min: null                # fewest sensors; null = the agent's tasks.n_min (CADRL: 10)
  n_max: null                # most sensors; null = the agent's tasks.n_max (CADRL: env.max_sensors)
  episodes: 5                # evaluation episodes per task and step
  deterministic: true        # evaluate each head at its mode (false: the sampled policy)
  trajectories: null         # K per inner step; null = the agent's (CADRL: 5)
  alpha: null                # inner step size; null = the agent's (CADRL: 0.1)
  adapt_seeds: 3             # R independent adaptation repeats (1..1000); a task's cost is the mean over its episodes and the R repeats
  planner: true              # also score the planning reference (policy=planner's defaults) on the same episodes
  compare: []                # other meta_test.json files of the same held-out tasks and episodes: one table with this run's rows (meta_test_table.md)
  output: null               # JSON path; null = <run dir>/meta_test.json

hydra:
  callbacks:
    run_dirs:                  # records which dirs existed: a failed start removes only what it made
      _target_: uav_torchrl.cli.RunDirRecorder
  run:
    dir: outputs/meta_test/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/meta_test/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra:job.num}_${uav_flat:${hydra:job.override_dirname}}
  job:
    chdir: false
  help:
    app_name: uav_torchrl.meta_test
    header: |
      python -m uav_torchrl.meta_test: adapt a trained policy to held-out tasks with k = 0..k_max inner
      REINFORCE steps and write meta_test.json (the deterministic cost after each k, per task and over the tasks).
      Examples:
        python -m uav_torchrl.meta_test checkpoint=outputs/train/<mlcadrl run>
        python -m uav_torchrl.meta_test checkpoint=outputs/train/<cadrl run> meta_test.steps=3 meta_test.count=5
        python -m uav_torchrl.meta_test checkpoint=null 'meta_test.compare=[a/meta_test.json,b/meta_test.json]'
    footer: |
      Exit status: 0 done, 2 bad input (one line says which).
      Use --hydra-help for Hydra's own options.
    template: |
      ${hydra.help.header}
      == Config (override any value: key=value) ==
      $CONFIG
      ${hydra.help.footer}
