# CADRL warm-started from the AoI heuristic scheduling by gain, then TRPO (beyond the paper; issue 21).
# The actor is cloned from the heuristic's actions and the critic fitted to its returns on demonstrations
# played in the training env (their frames count in the budget), then RL fine-tunes both.
defaults:
  - cadrl
  - warm_start: greedy_gain
  - override loss: trpo_finetune   # max_kl 0.02: larger steps fine-tune the clone further
  - _self_
