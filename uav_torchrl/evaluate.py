"""Evaluate a policy on a batched env: ``python -m uav_torchrl.evaluate policy=greedy``.

Prints a table and writes ``eval.json`` (``{"policy", "episodes", "metrics", "env"}``) to
``eval.output`` or the run dir.
"""

from __future__ import annotations

import json
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.utils import instantiate
from omegaconf import DictConfig

from uav_torchrl.training.evaluation import evaluate_policy, evaluation_report, format_table
from uav_torchrl.utils import tune_allocator


def run(cfg: DictConfig, policy_name: str, output_dir: Path) -> dict:
    """Builds env and policy from ``cfg``, evaluates and writes the report; returns it."""
    torch.manual_seed(cfg.seed)
    num_envs = min(cfg.eval.episodes, cfg.eval.num_envs)
    env = instantiate(cfg.env, batch_size=[num_envs], seed=cfg.seed, device=cfg.device)
    policy = instantiate(cfg.policy, env=env)
    metrics = evaluate_policy(
        env, policy, cfg.eval.episodes, env.config.horizon, deterministic=cfg.eval.deterministic
    )
    report = evaluation_report(policy_name, cfg.eval.episodes, metrics, env.config.to_dict())
    path = Path(cfg.eval.output) if cfg.eval.output else output_dir / "eval.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=2))
    print(format_table({policy_name: metrics}))
    print(f"wrote {path}")
    return report


@hydra.main(config_path="../conf", config_name="evaluate", version_base="1.3")
def main(cfg: DictConfig) -> None:
    tune_allocator()
    hc = HydraConfig.get()
    run(cfg, hc.runtime.choices["policy"], Path(hc.runtime.output_dir))


if __name__ == "__main__":
    main()
