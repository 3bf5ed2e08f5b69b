# python -m uav_torchrl.train [agent=cadrl] [agent/loss=trpo|ppo] [env=uav|gym] [trainer=default|smoke|paper] [logger=wandb|csv|none]
defaults:
  - agent: cadrl
  - env: uav
  - trainer: default
  - logger: wandb
  - _self_

seed: 0                      # seeds torch, the training env (seed) and the evaluation env (seed + 1)
device: cpu                  # where envs and networks live (cpu or cuda)
resume: null                 # RUN_DIR of an interrupted run: continue from its checkpoints/last.pt
compare_baselines: true      # after training on env=uav, print the AoI heuristic and random beside it

hydra:
  run:
    dir: outputs/train/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/train/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra:job.num}_${hydra:job.override_dirname}
  job:
    chdir: false
