# Adam on the sum of the loss's loss_* terms, several passes over each batch in minibatches (PPO's).
optimizer:
  _target_: torch.optim.Adam   # any torch.optim class (called with the parameters it steps)
  lr: 3.0e-4                   # learning rate (actor and critic)
epochs: 10                     # passes over the batch per iteration (GAE recomputed before each)
minibatch_size: 64             # frames per gradient step (null: the whole batch)
max_grad_norm: 0.5             # clip the gradient's norm (null: no clipping)
