# python -m uav_torchrl.evaluate [policy=greedy|random|idle | checkpoint=PATH] [env.<field>=...] [eval.episodes=...]
defaults:
  - env: uav
  - policy: greedy
  - override hydra/job_logging: uav
  - _self_

checkpoint: null             # a train run's dir or its checkpoints/last.pt: evaluate that agent instead of `policy`
seed: 0                      # env and policy seed
device: cpu                  # where the env runs (cpu or cuda)
compare_baselines: true      # with a checkpoint on env=uav: play the AoI heuristics and random on the agent's episodes and print them beside it
compare_planner: true        # ... and the planning reference (policy=planner's defaults)

eval:
  episodes: 100              # episodes to evaluate
  num_envs: 100              # episodes run in parallel (batch size of the env)
  output: null               # JSON path; null = <run dir>/eval.json
  deterministic: true        # stochastic policies act at their mode

hydra:
  callbacks:
    run_dirs:                  # records which dirs existed: a failed start removes only what it made
      _target_: uav_torchrl.cli.RunDirRecorder
  run:
    dir: outputs/evaluate/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/evaluate/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra:job.num}_${uav_flat:${hydra:job.override_dirname}}
  job:
    chdir: false
  help:
    app_name: uav_torchrl.evaluate
    header: |
      python -m uav_torchrl.evaluate: evaluate a heuristic policy or a trained agent; writes eval.json.
      Examples:
        python -m uav_torchrl.evaluate policy=greedy env.n_sensors=12
        python -m uav_torchrl.evaluate checkpoint=outputs/train/<run> eval.deterministic=false
        python -m uav_torchrl.evaluate -m policy=greedy,random env.sample_rate=0.1,0.3
    footer: |
      Exit status: 0 done, 2 bad input (one line says which).
      Use --hydra-help for Hydra's own options.
    template: |
      ${hydra.help.header}
      == Config groups (group=option) ==
      ${uav_groups:evaluate}

      == Config (override any value: node.key=value; the tree as YAML: --cfg job) ==
      ${uav_config:}

      ${hydra.help.footer}
