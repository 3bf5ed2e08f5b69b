# DQN baseline (paper V-A): the continuous move discretised; one flat categorical over speed x turn x schedule x offload.
defaults:
  - replay: default
  - target: soft
  - exploration: egreedy        # agent/exploration: epsilon-greedy, annealed over frames (docs/extending.md)
  - loss: dqn                   # agent/loss: TorchRL's DQNLoss (double_dqn, loss_function)
_target_: uav_torchrl.agents.dqn.DQN
_convert_: all
grid:
  speed_levels: 3              # speeds evenly in [0, max_speed] (0, 10, 20 m/s)
  turn_levels: 3               # turns evenly in [-max_turn, max_turn] (-60, 0, 60 degrees); 3 x 3 x (N + 1) x 2 = 378 actions at N = 20
q_cells: [256, 256]            # hidden widths of the Q-network
q_head: flat                   # flat (the paper's: one output per action) | dueling (TorchRL's DuelingMlpDQNet: value + centred advantages) | factored (value + move advantage + (schedule, offload) advantage: 9 + 42 outputs)
activation: relu
schedule_head: auto            # auto (per_sensor on env=uav, linear on a gymnasium task) | per_sensor (one MLP shared by the SNs adds a score per scheduled SN, as CADRL's default actor) | linear (the paper's plain network)
scorer_cells: [64, 64]         # hidden widths of the per-sensor scorer
gamma: 0.95                    # discount (0.99 as CADRL: the flat head stays at random's cost in 200k frames; docs/results.md)
lr: 1.0e-3                     # Adam learning rate
max_grad_norm: 10.0            # gradient clipping
