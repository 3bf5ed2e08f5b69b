# The default budget: 300k frames (3000 UAV episodes), about 2.5 minutes of CADRL here.
name: default                # the preset's name (the experiments' output folders: outputs/experiments/<study>/<name>)
total_frames: 300000         # env steps to collect (3000 UAV episodes)
frames_per_batch: 2000       # one on-policy batch (paper D = 2048; 2000 = 20 whole episodes)
num_envs: 40                 # envs collecting in parallel: a batch is half an episode of each
stagger: true                # spreads episodes over the horizon when a batch holds part of each
compile_policy: true         # torch.compile the collector's policy (about 15 s once; 2.4x faster steps)
compile_update: false        # torch.compile the off-policy agents' loss (dqn, ddpg, pdqn, mpdqn): a few seconds once, then a faster update; docs/benchmarks.md
collector: single            # single (one process) | multi_sync (TorchRL's MultiSyncCollector: trainer.workers processes step the envs) | ray (TorchRL's RayCollector: trainer.workers Ray actors; pip install '.[ray]')
workers: 2                   # processes (Ray actors) of a multi-process collector (a divisor of num_envs)
ray:                         # trainer.collector=ray only
  address: local             # local (a new Ray instance on this machine for the run) | a running cluster's address (host:port, or auto: RAY_ADDRESS or the latest one started here)
  cpus_per_worker: 1         # CPUs Ray reserves for each worker (also its torch threads unless OMP_NUM_THREADS is set)
eval_interval: 10            # iterations between deterministic evaluations
eval_episodes: 20            # episodes per evaluation (run in parallel)
checkpoint_interval: 10      # iterations between checkpoints (also on SIGINT/SIGTERM and at the end)
keep_checkpoints: []          # iterations whose checkpoint is also kept, as checkpoints/iteration_<n>.pt (e.g. [100, 300, 1000]: a budget curve from one run)
progress: true               # progress bar
eval_at_start: false          # also evaluate the policy before training (a row at frames 0)
