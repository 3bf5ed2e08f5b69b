# DDPG baseline (paper V-A): the discrete actions relaxed to continuous scores, decoded by argmax.
defaults:
  - replay: default
  - target: soft
  - exploration: gaussian       # agent/exploration: Gaussian noise on the relaxed vector, annealed over frames (docs/extending.md)
  - loss: ddpg                  # agent/loss: TorchRL's DDPGLoss
_target_: uav_torchrl.agents.ddpg.DDPG
_convert_: all
actor_cells: [256, 256]        # hidden widths of the deterministic actor
critic_cells: [256, 256]       # hidden widths of Q(s, relaxed action)
activation: relu
schedule_head: auto            # auto (per_sensor on env=uav, linear on a gymnasium task) | per_sensor (one MLP shared by the SNs adds a score per scheduled SN, as CADRL's default actor) | linear (the paper's plain network)
scorer_cells: [64, 64]         # hidden widths of the per-sensor scorer (actor's and critic's)
critic_schedule_head: linear   # linear (the paper's critic: an MLP of (state, action)) | per_sensor (the schedule enters as each SN's shared-MLP score weighted by its entry, the MLP sees move and offload: for discrete: gumbel's one-hots)
discrete: argmax               # argmax (the paper's: the critic scores the relaxed scores, the env gets their argmax) | gumbel (straight-through Gumbel-softmax one-hots: the critic scores the action taken)
temperature: 1.0               # the Gumbel-softmax's (discrete: gumbel)
gamma: 0.99                    # discount
actor_lr: 1.0e-4               # Adam learning rates
critic_lr: 1.0e-3
max_grad_norm: 10.0            # gradient clipping
