# python -m uav_torchrl.meta_test checkpoint=RUN_DIR [meta_test.steps=5] [meta_test.count=10] ...
defaults:
  - override hydra/job_logging: uav
  - _self_

checkpoint: ???              # a train run's dir (or its checkpoints/last.pt): MLCADRL, or CADRL (its actor adapts the same way)
seed: 0                      # the evaluation episodes' seed (adaptation trajectories: seeds 0..steps-1 of their own env)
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
  output: null               # JSON path; null = <run dir>/meta_test.json

hydra:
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
      REINFORCE steps and write meta_test.json (the deterministic cost after each k).
      Examples:
        python -m uav_torchrl.meta_test checkpoint=outputs/train/<mlcadrl run>
        python -m uav_torchrl.meta_test checkpoint=outputs/train/<cadrl run> meta_test.steps=3 meta_test.count=5
    footer: |
      Exit status: 0 done, 2 bad input (one line says which).
      Use --hydra-help for Hydra's own options.
    template: |
      ${hydra.help.header}
      == Config (override any value: key=value) ==
      $CONFIG
      ${hydra.help.footer}
