# python -m uav_torchrl.plot_episode [policy=greedy|greedy_tuned|random|idle | checkpoint=PATH] [env.<field>=...] [out=FILE.png]
defaults:
  - env: uav
  - policy: greedy
  - override hydra/job_logging: uav
  - _self_

checkpoint: null             # a train run's dir or its checkpoints/last.pt: plot that agent instead of `policy`
seed: 0                      # the episode's env seed (and the policy's)
device: cpu                  # where the env runs
out: null                    # the figure's path (.png; a .pdf is written beside it); null = <run dir>/episode.png

eval:                        # one episode (what evaluate's policy builder reads)
  episodes: 1
  num_envs: 1
  deterministic: true        # stochastic policies act at their mode

hydra:
  callbacks:
    run_dirs:                  # records which dirs existed: a failed start removes only what it made
      _target_: uav_torchrl.cli.RunDirRecorder
  run:
    dir: outputs/plot_episode/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/plot_episode/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra:job.num}_${uav_flat:${hydra:job.override_dirname}}
  job:
    chdir: false
  help:
    app_name: uav_torchrl.plot_episode
    header: |
      python -m uav_torchrl.plot_episode: one episode of a heuristic or a trained agent, drawn: the UAV's path over
      the sensor map with its schedule and offload events, its energy and mode, and every sensor's AoI over time.
      Examples:
        python -m uav_torchrl.plot_episode policy=greedy_tuned out=episode.png
        python -m uav_torchrl.plot_episode checkpoint=outputs/train/<run> env.n_sensors=12
    footer: |
      Exit status: 0 done, 2 bad input (one line says which).
      Use --hydra-help for Hydra's own options.
    template: |
      ${hydra.help.header}
      == Config groups (group=option) ==
      ${uav_groups:plot_episode}

      == Config (override any value: node.key=value; the tree as YAML: --cfg job) ==
      ${uav_config:}

      ${hydra.help.footer}
