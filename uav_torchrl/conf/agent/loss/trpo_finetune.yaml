# TRPO with twice the paper's KL step, for fine-tuning a cloned policy (agent=cadrl_warm).
# The lever that helped after a warm start (docs/results.md, issue 21's ablation).
defaults:
  - trpo
  - _self_
max_kl: 0.02                 # epsilon, KL trust region (trpo: 0.01)
