# Polyak-averaged target networks after every update (TorchRL SoftUpdate).
_target_: torchrl.objectives.SoftUpdate
_partial_: true
tau: 0.005                   # share of the online weights mixed in per update
