# @package _global_
# Hyperparameter search (Hydra's Optuna sweeper, TPE): CADRL's trust region, critic learning rate and
# GAE lambda, minimising the final deterministic cost that the train entry point returns.
# python -m uav_torchrl.train -m experiment=optuna_cadrl [budget=reduced|smoke] [hydra.sweeper.n_trials=20]
# Results: <sweep dir>/optimization_results.yaml (the best parameters and cost); every trial a job folder.
defaults:
  - override /budget: reduced
  - override /hydra/sweeper: optuna
existing: continue             # launched again, the study keeps its finished jobs and resumes the interrupted ones
logger:
  group: optuna_cadrl  # the wandb group of every trial
hydra:
  sweep:
    dir: outputs/experiments/optuna_cadrl/${trainer.name}
  sweeper:
    direction: minimize
    study_name: optuna_cadrl
    storage: null      # in memory; a database URL (sqlite:///optuna.db) keeps the study across launches
    n_trials: 16
    n_jobs: 2          # trials launched at a time (through the launcher: joblib by default)
    sampler:
      seed: 0
    params:
      agent.loss.max_kl: tag(log, interval(0.002, 0.05))
      agent.optim.optimizer.lr: tag(log, interval(1.0e-4, 3.0e-3))   # the critic's (agent/optim=trpo)
      agent.lmbda: choice(0.9, 0.95, 0.98)
