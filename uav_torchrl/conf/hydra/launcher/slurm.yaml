# An example Slurm launcher (Hydra's submitit plugin); copy it and set your cluster's values:
#   python -m uav_torchrl.train -m experiment=fig4_sensors budget=paper hydra/launcher=slurm hydra.launcher.partition=cpu
# Every job of the sweep is one task of an sbatch array. Before its time limit (signal_delay_s) Slurm
# sends SIGUSR2: the run checkpoints and stops; launching the same command again (existing=continue, the studies'
# default) keeps the finished jobs and resumes the stopped ones.
defaults:
  - submitit_slurm
partition: null              # your cluster's partition (null: its default)
timeout_min: 240             # per job; budget=paper off-policy runs (750k updates, ~40 ms each on 2 cores) need ~8 h: they resume over several launches
cpus_per_task: 2             # a run steps its batched env and its networks on 1-2 threads
mem_gb: 8                    # the off-policy replay buffer of 100k transitions takes ~150 MB; torch itself ~1 GB
array_parallelism: 64        # jobs running at once
setup: []                    # shell lines before each job, e.g. ["source /path/to/uav_torchrl/.venv/bin/activate"]
