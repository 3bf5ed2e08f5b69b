# TorchRL's TensorboardLogger: event files under <run dir>/tensorboard (`tensorboard --logdir outputs`).
backend: tensorboard
name: null                   # run name; null = the run dir's name
