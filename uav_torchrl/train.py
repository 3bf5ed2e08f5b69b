"""Train an agent: ``python -m uav_torchrl.train [agent=cadrl] [trainer=smoke] [env=gym ...]``.

The run dir gets ``.hydra/``, ``metrics.csv``, ``checkpoints/last.pt``, ``eval.json`` and, on
the UAV task, ``baselines.json`` (the AoI heuristic and random on the same evaluation episodes);
``resume=RUN_DIR`` continues an interrupted run.
"""

from __future__ import annotations

import json
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from uav_torchrl.agents.heuristics import greedy_policy, random_policy
from uav_torchrl.training.evaluation import evaluate_policy, format_table
from uav_torchrl.training.experiment import Experiment
from uav_torchrl.utils import tune_allocator


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    tune_allocator()
    hc = HydraConfig.get()
    name = hc.runtime.choices["agent"]
    experiment = Experiment(cfg, Path(hc.runtime.output_dir), name=name)
    report = experiment.run()
    rows = {name: report["metrics"]}
    env = experiment.eval_env
    if cfg.compare_baselines and hasattr(env, "tasks"):
        baselines = {}
        for label, make in (("greedy", greedy_policy), ("random", random_policy)):
            env.set_seed(cfg.seed + 1)  # the evaluation episodes the agent was scored on
            baselines[label] = evaluate_policy(env, make(env), cfg.trainer.eval_episodes,
                                               env.max_episode_steps)  # fmt: skip
        (experiment.run_dir / "baselines.json").write_text(json.dumps(baselines, indent=2))
        rows.update(baselines)
    print(format_table(rows))
    print(f"run dir: {experiment.run_dir}")


if __name__ == "__main__":
    main()
