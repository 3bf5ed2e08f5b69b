# Tiny budget for tests, CI and docs (seconds).
name: smoke                # the preset's name (the experiments' output folders: outputs/experiments/<study>/<name>)
total_frames: 4000
frames_per_batch: 1000
num_envs: 10
stagger: false
compile_policy: false
compile_update: false        # torch.compile the off-policy agents' loss (dqn, ddpg, pdqn, mpdqn): a few seconds once, then a faster update; docs/benchmarks.md
collector: single            # single (one process) | multi_sync (TorchRL's MultiSyncCollector: trainer.workers processes step the envs) | ray (TorchRL's RayCollector: trainer.workers Ray actors; pip install '.[ray]')
workers: 2                   # processes (Ray actors) of a multi-process collector (a divisor of num_envs)
ray:                         # trainer.collector=ray only
  address: local             # local (a new Ray instance on this machine for the run) | a running cluster's address (host:port, or auto: RAY_ADDRESS or the latest one started here)
  cpus_per_worker: 1         # CPUs Ray reserves for each worker (also its torch threads unless OMP_NUM_THREADS is set)
eval_interval: 2
eval_episodes: 4
checkpoint_interval: 1
keep_checkpoints: []          # iterations whose checkpoint is also kept, as checkpoints/iteration_<n>.pt (e.g. [100, 300, 1000]: a budget curve from one run)
progress: false
eval_at_start: false          # also evaluate the policy before training (a row at frames 0)
