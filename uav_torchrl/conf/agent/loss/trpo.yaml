# TRPO (Schulman et al. 2015) on the actor, its own natural-gradient step (uav_torchrl.objectives.TRPOLoss); the critic by agent/optim=trpo.
defaults:
  - override /agent/optim@_global_.agent.optim: trpo   # (the @: agent.optim, not a key under agent.loss)
_target_: uav_torchrl.objectives.TRPOLoss
max_kl: 0.01                 # epsilon, KL trust region
damping: 0.1                 # Fisher damping in conjugate gradient
cg_iters: 10                 # conjugate-gradient iterations
backtrack_iters: 10          # line-search steps
backtrack_coeff: 0.5          # step shrink per line-search try (the TRPO paper's code; 0.8 took about 6 tries an update late in training)
kl_constraint: separate     # separate (paper Alg. 1: one TRPO step per head) | per_head (one step, each head within max_kl) | joint
normalize_advantage: true    # standardise GAE advantages over the batch
fisher_fraction: 0.1         # share of the batch for Fisher-vector products (rllab's subsample_factor)
fvp: gauss_newton            # exact Fisher-vector products: gauss_newton (J^T H J v) | double_backprop
