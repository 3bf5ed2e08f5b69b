# TLCADRL (paper V-A): CADRL fine-tuned from a policy trained on another task (transfer learning).
defaults:
  - cadrl
  - _self_
init_from: ???                 # the source run (its dir or checkpoints/last.pt): its actor and critic start this run
