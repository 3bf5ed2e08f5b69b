# MP-DQN (Bester et al. 2019): P-DQN with a multi-pass Q-network (no Q value depends on another pair's parameters).
defaults:
  - pdqn
  - _self_
multi_pass: true
q_cells: [128, 128]            # K = 42 passes a state: at 256 x 256 and 128 transitions an update costs 53 ms here (12 ms at these widths)
replay:
  batch_size: 64
