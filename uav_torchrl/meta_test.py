"""Meta-test: ``python -m uav_torchrl.meta_test checkpoint=RUN_DIR [meta_test.steps=5]``.

Adapts a trained policy to held-out tasks with ``k = 0..k_max`` inner REINFORCE steps (each on
``K`` fresh trajectories per task) and evaluates the adapted parameters deterministically after
each ``k`` (:func:`~uav_torchrl.meta.adaptation.adaptation_curve`). An MLCADRL checkpoint adapts
with its own ``alpha``, ``K``, baseline and held-out tasks; a CADRL checkpoint's actor adapts the
same way (its defaults: MLCADRL's), so the curves compare. Writes ``meta_test.json``:
``{"method", "tasks", "steps": [{"step", "frames", "cost": {"mean", "std", "n"}}, ...]}``.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from uav_torchrl.agents.mlcadrl import MLCADRL
from uav_torchrl.cli import entry_point
from uav_torchrl.envs import TaskSampler
from uav_torchrl.errors import check_number, config_scope
from uav_torchrl.evaluate import load_agent
from uav_torchrl.meta import MAML
from uav_torchrl.meta.adaptation import adaptation_curve
from uav_torchrl.training.evaluation import mean_ci
from uav_torchrl.utils import tune_allocator

log = logging.getLogger("uav_torchrl.meta_test")
# What a CADRL checkpoint adapts with (MLCADRL's defaults, conf/agent/mlcadrl.yaml).
DEFAULTS = {"count": 10, "seed": 1000, "n_min": 10, "trajectories": 5, "alpha": 0.1}


def run(cfg: DictConfig, output_dir: Path) -> dict:
    """Loads the checkpoint, runs the protocol, writes and returns the report."""
    torch.manual_seed(cfg.seed)
    mt = cfg.meta_test
    check_number("meta_test.steps", mt.steps, 0, integer=True)
    check_number("meta_test.episodes", mt.episodes, 1, integer=True)
    agent, env_cfg, payload = load_agent(Path(cfg.checkpoint), [], cfg.device, cfg.seed)
    saved = OmegaConf.create(payload["config"]).agent
    meta = isinstance(agent, MLCADRL)

    def option(name: str, default):
        given = mt.get(name)
        return given if given is not None else default

    own = dict(saved.get("tasks", {})) if meta else {}
    test = dict(saved.get("test_tasks", {})) if meta else {}
    count = option("count", test.get("count", DEFAULTS["count"]))
    check_number("meta_test.count", count, 1, integer=True)
    env = instantiate(env_cfg, batch_size=[count * mt.episodes], seed=cfg.seed, device=cfg.device)
    options = {
        "n_min": option("n_min", own.get("n_min", DEFAULTS["n_min"])),
        "n_max": option("n_max", own.get("n_max", env.config.n_max)),
        "seed": option("seed", test.get("seed", DEFAULTS["seed"])),
        **{k: own[k] for k in ("sample_rate_range", "solar_prob_range") if own.get(k)},
    }
    with config_scope("meta_test"):
        tasks = TaskSampler.from_options(env.config, options).sample(count)
    trajectories = option("trajectories", agent.trajectories if meta else DEFAULTS["trajectories"])
    alpha = option("alpha", agent.maml.alpha if meta else DEFAULTS["alpha"])
    if meta:
        maml, values = agent.maml, agent._values()
        maml.alpha = alpha
        gamma, lmbda, normalize = agent.gamma, agent.lmbda, agent.normalize
    else:
        with config_scope("meta_test"):
            maml = MAML(agent.actor, alpha=alpha)
        values, gamma, lmbda, normalize = None, saved.gamma, saved.lmbda, True
    adapt_env = instantiate(env_cfg, batch_size=[count * trajectories], seed=0, device=cfg.device)
    curve, _ = adaptation_curve(maml, adapt_env, env, tasks, trajectories=trajectories,
                                steps=mt.steps, gamma=gamma, lmbda=lmbda, values=values,
                                normalize=normalize, deterministic=mt.deterministic)  # fmt: skip
    name = payload.get("name", "agent")
    report = {
        "method": name,
        "tasks": count,
        "steps": [
            {"step": p["step"], "frames": p["frames"], "cost": p["metrics"]["cost"]} for p in curve
        ],  # fmt: skip
    }
    path = Path(mt.output) if mt.output else output_dir / "meta_test.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=2))
    episodes = path.with_name(path.stem + "_episodes.json")  # each episode's cost, for pairing
    episodes.write_text(json.dumps({"steps": [p["costs"] for p in curve]}))
    mode = "deterministic" if mt.deterministic else "sampled"
    lines = [f"{name}: {mode} cost on {count} held-out tasks ({mt.episodes} episodes each) after "
             f"k inner steps of {trajectories} trajectories, alpha {alpha}; the change from k=0 "
             "is paired over the same episodes (mean and 95% interval)"]  # fmt: skip
    for p in curve:
        change = mean_ci([b - a for a, b in zip(curve[0]["costs"], p["costs"], strict=True)])
        cost = p["metrics"]["cost"]
        lines.append(f"  k={p['step']:<3} frames/task={p['frames']:<6} cost {cost['mean']:.1f} ± "
                     f"{cost['std']:.1f}   change {change[0]:+.1f} ± {change[1]:.1f}")  # fmt: skip
    log.info("%s\nwrote %s and %s", "\n".join(lines), path, episodes)
    return report


@hydra.main(config_path="conf", config_name="meta_test", version_base="1.3")
@entry_point
def main(cfg: DictConfig) -> None:
    tune_allocator()
    run(cfg, Path(HydraConfig.get().runtime.output_dir))


if __name__ == "__main__":
    main()
