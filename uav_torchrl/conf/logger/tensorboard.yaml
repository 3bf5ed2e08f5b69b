# TorchRL's TensorboardLogger: event files in <run dir>/tensorboard/<run name>/ (`tensorboard --logdir outputs`).
backend: tensorboard
name: null                   # run name; null = the run dir's name
