# python -m uav_torchrl.evaluate [policy=greedy|random|idle | checkpoint=PATH] [env.<field>=...] [eval.episodes=...]
defaults:
  - env: uav
  - policy: greedy
  - _self_

checkpoint: null             # a train run's checkpoints/last.pt: evaluate that agent instead of `policy`
seed: 0                      # env and policy seed
device: cpu                  # where the env runs (cpu or cuda)

eval:
  episodes: 100              # episodes to evaluate
  num_envs: 100              # episodes run in parallel (batch size of the env)
  output: null               # JSON path; null = <run dir>/eval.json
  deterministic: true        # stochastic policies act at their mode

hydra:
  run:
    dir: outputs/evaluate/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/evaluate/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra:job.num}_${hydra:job.override_dirname}
  job:
    chdir: false
