"""Evaluate a policy on a batched env: ``python -m uav_torchrl.evaluate policy=greedy`` or a
trained agent with ``checkpoint=RUN_DIR`` (or its ``checkpoints/last.pt``).

Prints a table and writes ``eval.json`` (``{"policy", "episodes", "metrics", "env", "seconds"}``) to
``eval.output`` or the run dir. With a checkpoint the env is the one the agent was trained on,
changed by any ``env.<field>=...`` given on the command line, and on the UAV task the simple
policies (:func:`evaluate_baselines`: the AoI heuristics, random and, with ``compare_planner``,
the planning reference) play the same episodes beside it (``compare_baselines``), as after a
train run; ``eval.json`` holds them under ``"baselines"``.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Mapping
from pathlib import Path

import hydra
import torch
from hydra._internal.utils import _locate  # what instantiate imports a _target_ with
from hydra.core.hydra_config import HydraConfig
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from uav_torchrl.agents.base import Agent
from uav_torchrl.agents.heuristics import greedy_policy, random_policy, tune_greedy_speed
from uav_torchrl.agents.planner import planner_policy
from uav_torchrl.cli import entry_point, one_line_hydra_errors
from uav_torchrl.components import check_targets, make_agent
from uav_torchrl.errors import config_scope
from uav_torchrl.training.checkpoint import CheckpointError, config_mismatch, load_checkpoint
from uav_torchrl.training.evaluation import (
    evaluate_episodes,
    evaluate_policy,
    evaluation_report,
    format_table,
    summarize,
)
from uav_torchrl.training.experiment import fresh_networks
from uav_torchrl.training.resume import checkpoint_path
from uav_torchrl.training.run_names import agent_label
from uav_torchrl.utils import tune_allocator

one_line_hydra_errors()  # Hydra's own errors (an unknown key, ...) as one line, exit 2

log = logging.getLogger("uav_torchrl.evaluate")


def load_agent(checkpoint: Path, env_overrides: list[str], device: str,
               seed: int = 0) -> tuple[Agent, DictConfig, dict]:  # fmt: skip
    """The agent of a train run's checkpoint (``RUN_DIR`` or its ``checkpoints/last.pt``), built
    from the run's own config on its env with ``env_overrides`` (``env.key=value``) applied;
    returns it with that env config and the checkpoint. A checkpoint that does not fit the
    changed env is a :class:`CheckpointError` naming what changed."""
    path = checkpoint_path(checkpoint)
    payload = load_checkpoint(path)
    saved = OmegaConf.create(payload["config"])
    env_cfg = OmegaConf.merge(saved.env, OmegaConf.from_dotlist(
        [o.removeprefix("env.") for o in env_overrides if o.startswith("env.")]))  # fmt: skip
    with config_scope("env"):  # the agent's own layout (an MLCADRL agent needs its I x K envs)
        env = instantiate(env_cfg, batch_size=[saved.trainer.num_envs], seed=seed, device=device)
    agent = make_agent(saved.agent, env=env, device=device, **fresh_networks(saved.agent, payload),
                       **evaluation_only(saved.agent))  # fmt: skip
    try:
        agent.load_checkpoint_state(payload["agent"])
    except (RuntimeError, KeyError, ValueError) as err:  # ValueError: TorchRL losses' params
        changed = config_mismatch({"env": OmegaConf.to_container(saved.env)},
                                  {"env": OmegaConf.to_container(env_cfg)},
                                  ignore=("env.kernel",))  # fmt: skip
        if not changed:  # the run's own config builds other networks: another code version
            root = err
            while root.__cause__ is not None:  # tensordict wraps torch's size mismatch
                root = root.__cause__
            reason = str(root).splitlines()[0]
            raise CheckpointError(
                f"{path} does not fit the agent its own config builds ({reason}): was it "
                "written by another version of uav_torchrl?"
            ) from err
        raise CheckpointError(
            f"{path} does not fit this env: the agent was {'; '.join(changed)} (its networks "
            "are sized by env.max_sensors, or env.n_sensors when that is null: a checkpoint "
            "runs tasks with up to that many sensors)"
        ) from err
    return agent, env_cfg, payload


# The simple policies of :func:`evaluate_baselines` as results tables name them.
BASELINE_NAMES = {
    "greedy": "AoI heuristic (paper: full speed)",
    "greedy_tuned": "AoI heuristic at its best speed",
    "greedy_gain": "AoI heuristic at its best speed, scheduling by expected gain",
    "random": "random",
}
PLANNER_NAME = "planner (lookahead over the gain heuristic)"


def evaluate_baselines(env, seed: int, episodes: int,
                       planner: bool = False) -> dict[str, dict[str, torch.Tensor]]:  # fmt: skip
    """Each metric per episode ``[episodes]`` of the paper's AoI heuristic (``greedy``: full
    speed), the AoI heuristic at its best speed (``greedy_tuned``: cruising at the speed
    :func:`tune_greedy_speed` picks on other episodes; its ``speed`` is a metric too), the same
    scheduling by expected gain (``greedy_gain``, at that speed), random and, with ``planner``,
    the planning reference (``planner``: ``policy=planner``'s defaults, its lookahead seeded
    from ``seed``; ``seconds_per_episode`` is a metric of it), ``env`` reseeded with ``seed``
    before each so that all play the episodes a policy evaluated after ``env.set_seed(seed)``
    played."""
    speed = tune_greedy_speed(env, seed, episodes)
    policies = {
        "greedy": greedy_policy(env),
        "greedy_tuned": greedy_policy(env, speed, cruise=True),
        "greedy_gain": greedy_policy(env, speed, cruise=True, schedule="gain"),
        "random": random_policy(env),
    }
    if planner:
        policies["planner"] = planner_policy(env, base_speed=speed, seed=seed)
    out = {}
    for label, policy in policies.items():
        env.set_seed(seed)
        start = time.perf_counter()
        out[label] = evaluate_episodes(env, policy, episodes, env.max_episode_steps)
        if label == "planner":
            out[label]["seconds_per_episode"] = torch.full(
                (episodes,), (time.perf_counter() - start) / episodes
            )
    out["greedy_tuned"]["speed"] = torch.full((episodes,), speed)
    return out


def references(env, seed: int, episodes: int, planner: bool) -> dict[str, dict]:
    """:func:`evaluate_baselines` summarised (``{label: {metric: {"mean", "std", "n"}}}``): the
    rows a train run or a checkpoint's evaluation prints beside the agent's."""
    played = evaluate_baselines(env, seed, episodes, planner=planner)
    return {label: summarize(metrics) for label, metrics in played.items()}


def evaluation_only(agent_cfg: DictConfig) -> dict[str, None]:
    """None for the components of ``agent_cfg`` that only training uses (the agent class's
    ``training_only``: CADRL's loss and optim), so that they are neither imported nor built."""
    check_targets({"_target_": agent_cfg.get("_target_")}, "agent")
    agent = _locate(agent_cfg._target_)
    return {key: None for key in getattr(agent, "training_only", ()) if key in agent_cfg}


def build_policy(cfg: DictConfig, env_overrides: list[str]):
    """``(env, policy, name)``: a heuristic from ``cfg.policy``, or the actor of
    ``cfg.checkpoint`` (for MLCADRL the unadapted meta-policy: ``meta_test`` adapts it) on its
    training env with ``env_overrides`` applied."""
    num_envs = min(cfg.eval.episodes, cfg.eval.num_envs)
    if not cfg.get("checkpoint"):
        check_targets(cfg.env, "env")
        check_targets(cfg.policy, "policy")
        with config_scope("env"):
            env = instantiate(cfg.env, batch_size=[num_envs], seed=cfg.seed, device=cfg.device)
        return env, instantiate(cfg.policy, env=env), None
    agent, env_cfg, payload = load_agent(Path(cfg.checkpoint), env_overrides, cfg.device,
                                         cfg.seed)  # fmt: skip
    env = instantiate(env_cfg, batch_size=[num_envs], seed=cfg.seed, device=cfg.device)
    return env, agent.actor, agent_label(payload.get("choices"), payload.get("name", "agent"))


def run(cfg: DictConfig, policy_name: str, output_dir: Path,
        env_overrides: list[str] | None = None) -> dict:  # fmt: skip
    """Builds env and policy from ``cfg``, evaluates and writes the report; returns it."""
    torch.manual_seed(cfg.seed)
    env, policy, trained = build_policy(cfg, env_overrides or [])
    name = trained or policy_name
    start = time.perf_counter()
    metrics = evaluate_policy(env, policy, cfg.eval.episodes, env.max_episode_steps,
                              deterministic=cfg.eval.deterministic)  # fmt: skip
    seconds = time.perf_counter() - start
    env_dict = env.config.to_dict() if hasattr(env, "config") else OmegaConf.to_container(cfg.env)
    report = evaluation_report(name, cfg.eval.episodes, metrics, env_dict)
    report["seconds"] = seconds  # the evaluation's wall-clock (a planner's cost)
    rows: dict[str, Mapping] = {name: metrics}
    if trained and cfg.compare_baselines and hasattr(env, "tasks"):  # the agent's episodes
        report["baselines"] = references(env, cfg.seed, cfg.eval.episodes, cfg.compare_planner)
        rows.update(report["baselines"])
    path = Path(cfg.eval.output) if cfg.eval.output else output_dir / "eval.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=2))
    log.info("%s", format_table(rows))
    log.info("%.1f s for %d episodes", seconds, cfg.eval.episodes)
    log.info("wrote %s", path)
    return report


def run_policy_job(run_fn, cfg: DictConfig):
    """``run_fn(cfg, policy choice, run dir, command-line overrides)`` of the Hydra job now
    running (the entry points that take ``policy=`` or ``checkpoint=``)."""
    tune_allocator()
    hc = HydraConfig.get()
    return run_fn(cfg, hc.runtime.choices["policy"], Path(hc.runtime.output_dir),
                  list(hc.overrides.task))  # fmt: skip


@hydra.main(config_path="conf", config_name="evaluate", version_base="1.3")
@entry_point
def main(cfg: DictConfig) -> None:
    run_policy_job(run, cfg)


if __name__ == "__main__":
    main()
