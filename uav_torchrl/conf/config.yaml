# python -m uav_torchrl.train [agent=cadrl] [agent/loss=trpo|ppo] [env=uav|gym] [trainer=default|smoke|paper] [logger=wandb|csv|none]
defaults:
  - agent: cadrl
  - env: uav
  - trainer: default
  - budget: null                                 # a scale: default | reduced | paper | smoke (selects the trainer preset)
  - optional agent_budget: ${agent}_${trainer}   # an agent's own budget for a trainer preset (agent_budget/<agent>_<trainer>.yaml)
  - logger: wandb
  - _self_
  - experiment: null           # a study (experiment/<name>.yaml): its sweep, seeds, budget and wandb group; with -m
  - override hydra/job_logging: uav
  - override hydra/launcher: joblib   # multiruns spread over the local cores (hydra/launcher=basic: one after another)

seed: 0                      # seeds torch, the training env (seed) and the evaluation env (seed + 1)
device: cpu                  # where envs and networks live (cpu or cuda)
resume: null                 # RUN_DIR of an interrupted run: continue it with its own config (budgets, logging and device may be overridden)
existing: refuse             # a run dir that holds a run (a checkpoint, metrics.csv or eval.json): refuse (an error, exit 2) | continue (keep it if finished, resume it if checkpointed; the studies' default) | overwrite (delete its files, train anew)
compare_baselines: true      # after training on env=uav, print the AoI heuristics and random beside it
compare_planner: true        # ... and the planning reference (policy=planner's defaults; about 0.5 s an episode here)
job: null                    # the function a job runs instead of one training run (module.function; experiment=fig7_task_change sets its own: a chain of runs)

hydra:
  callbacks:
    run_dirs:                  # records which dirs existed: a failed start removes only what it made
      _target_: uav_torchrl.cli.RunDirRecorder
  run:
    dir: ${uav_run_dir:${resume},outputs/train/${now:%Y-%m-%d_%H-%M-%S}}
  output_subdir: ${uav_output_subdir:${resume}}
  sweep:
    dir: outputs/train/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra:job.num}_${uav_flat:${hydra:job.override_dirname}}
  job:
    chdir: false
    config:
      override_dirname:
        exclude_keys: ${uav_dirname_excludes:}   # a job's folder names what it learns: not the study and budget (its sweep dir names both), logging, progress, device or the comparisons printed beside it
  help:
    app_name: uav_torchrl.train
    header: |
      python -m uav_torchrl.train: train an agent (CADRL by default) on the UAV task or a gymnasium task.
      Examples:
        python -m uav_torchrl.train trainer=smoke                 # seconds
        python -m uav_torchrl.train agent/loss=ppo env.n_sensors=12
        python -m uav_torchrl.train resume=outputs/train/<run>    # continue an interrupted run
        python -m uav_torchrl.train -m seed=0,1,2                 # a Hydra multirun
    footer: |
      Exit status: 0 done, 2 bad input (one line says which), 3 training turned non-finite,
      4 a collector's worker died, 128 + signal (130 SIGINT, 143 SIGTERM) stopped; after 4 and
      128 + signal the run is checkpointed: resume=RUN_DIR continues it.
      Use --hydra-help for Hydra's own options.
    template: |
      ${hydra.help.header}
      == Config groups (group=option) ==
      ${uav_groups:config}

      == Config (override any value: node.key=value; the tree as YAML: --cfg job) ==
      ${uav_config:}

      ${hydra.help.footer}
