# P-DQN baseline (paper V-A, Xiong et al. 2018): (schedule, offload) pairs, each with its own move parameters.
defaults:
  - replay: default
  - target: soft
  - exploration: egreedy        # agent/exploration: epsilon-greedy over the pairs, annealed over frames
  - parameter_noise: gaussian   # agent/parameter_noise: Gaussian noise on the parameters, annealed the same way
  - loss: pdqn                  # agent/loss: PDQNLoss (uav_torchrl.objectives.pdqn)
_target_: uav_torchrl.agents.pdqn.PDQN
_convert_: all
parameter_cells: [256, 256]    # hidden widths of x(s), the 2 K move parameters (K = 2 (N + 1) pairs)
q_cells: [256, 256]            # hidden widths of Q(s, x)
activation: relu
schedule_head: auto            # auto (per_sensor on env=uav, linear on a gymnasium task) | per_sensor (one MLP shared by the SNs adds a score per scheduled SN, as CADRL's default actor) | linear (the paper's plain network)
scorer_cells: [64, 64]         # hidden widths of the per-sensor scorer
multi_pass: false              # true: MP-DQN (agent=mpdqn), one pass per pair seeing only its own parameters
gamma: 0.99                    # discount
q_lr: 1.0e-3                   # Adam learning rates
parameter_lr: 1.0e-4
max_grad_norm: 10.0            # gradient clipping
