# TRPO's critic regression (the loss steps its actor itself): Adam on the critic in minibatches (SPEC 4).
optimizer:
  _target_: torch.optim.Adam   # any torch.optim class (called with the critic's parameters)
  lr: 1.0e-3                   # the critic's learning rate
  fused: true                  # one fused kernel a step (1.19 against 1.33 ms at 64 rows here)
epochs: 3                      # passes over the batch per iteration
minibatch_size: 64             # J, critic minibatch
max_grad_norm: null            # none: the critic's regression clips nothing
