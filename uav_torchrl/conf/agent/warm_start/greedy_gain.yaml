# agent/warm_start=greedy_gain: clone the AoI heuristic that schedules by expected gain
# (policy=greedy_gain) before RL (agents/warm_start.py); any CADRL agent takes it.
heuristic:                   # the AoI heuristic cloned (policy=greedy_gain's options)
  speed: 10.0                # m/s, cruising
  cruise: true
  schedule: gain             # target | gain
episodes: 200                # demonstration episodes (at least; rounds of trainer.num_envs)
epochs: 10                   # Adam passes over them, actor and critic
lr: 1.0e-3                   # Adam learning rate
minibatch_size: 256          # rows per Adam step
move_weight: 1.0             # weight of the move's squared error (half-widths) beside the discrete heads' NLL
move_scale: 0.3              # the move head's pre-tanh std after cloning (RL's exploration)
