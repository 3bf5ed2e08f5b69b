# Target networks copied every few updates (TorchRL HardUpdate; the original DQN's).
_target_: torchrl.objectives.HardUpdate
_partial_: true
value_network_update_interval: 1000   # updates between copies
