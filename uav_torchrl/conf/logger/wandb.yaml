# wandb, offline by default: every file stays under <run dir>/wandb; `wandb sync` uploads later.
backend: wandb
mode: offline                # offline | online
project: uav_torchrl
group: null                  # e.g. an experiment name, to group a sweep's runs
name: null                   # run name; null = the run dir's name
