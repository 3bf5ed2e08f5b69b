"""Training: the loop (``experiment``), its collectors, checkpoints, logging, evaluation, resuming
and the run dir."""
