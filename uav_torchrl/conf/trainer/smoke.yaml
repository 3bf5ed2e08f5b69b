# Tiny budget for tests, CI and docs (seconds).
name: smoke                # the preset's name (the experiments' output folders: outputs/experiments/<study>/<name>)
total_frames: 4000
frames_per_batch: 1000
num_envs: 10
stagger: false
compile_policy: false
collector: single            # single (one process) | multi_sync (TorchRL's MultiSyncCollector: trainer.workers processes step the envs)
workers: 2                   # processes of a multi-process collector (a divisor of num_envs)
eval_interval: 2
eval_episodes: 4
checkpoint_interval: 1
progress: false
eval_at_start: false          # also evaluate the policy before training (a row at frames 0)
