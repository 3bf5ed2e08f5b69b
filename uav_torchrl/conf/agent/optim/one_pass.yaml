# Adam, each frame of a batch used once: for losses with no ratio to correct a moved policy (A2C, REINFORCE).
optimizer:
  _target_: torch.optim.Adam   # any torch.optim class (called with the parameters it steps)
  lr: 1.0e-3                   # learning rate (actor and critic)
epochs: 1                      # one pass: the gradient is on-policy for the first step, close to it after
minibatch_size: 500            # frames per gradient step: four steps a batch of 2000
max_grad_norm: 0.5             # clip the gradient's norm (null: no clipping)
