"""Meta-test: ``python -m uav_torchrl.meta_test checkpoint=RUN_DIR [meta_test.steps=5]``.

Adapts a trained policy to held-out tasks with ``k = 0..k_max`` inner REINFORCE steps (each on
``K`` fresh trajectories per task) and evaluates the adapted parameters deterministically after
each ``k`` (:func:`~uav_torchrl.meta.adaptation.adaptation_curve`), ``meta_test.adapt_seeds``
times with independent adaptation trajectories (their own seed stream, never the evaluation's).
An MLCADRL checkpoint adapts with its own ``alpha``, ``K``, baseline and held-out tasks; a CADRL
checkpoint's actor (``agent=cadrl``, ``agent=cadrl_dr``) adapts the same way with MLCADRL's
defaults (``alpha`` 0.1, K 5, its own trained critic as the baseline, the default held-out
tasks), so the curves compare. The heuristics play the same episodes.

Writes ``meta_test.json``: ``{"method", "tasks", "protocol", "steps": [{"step", "frames",
"cost": {"mean", "std", "n"}, "per_task", "over_tasks", "change", "vs_greedy_tuned",
"repeats"}, ...], "heuristics": {name: {"cost", "per_task", "over_tasks"}}}``
(:mod:`uav_torchrl.meta.summary`: intervals over the tasks), ``meta_test_episodes.json`` (every
episode's cost) and, with ``meta_test.compare=[other meta_test.json, ...]``,
``meta_test_table.md``: one table of this run beside the others and the heuristics
(``checkpoint=null`` tabulates the files alone).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.utils import instantiate
from omegaconf import DictConfig

from uav_torchrl.agents.mlcadrl import MLCADRL, held_out_tasks
from uav_torchrl.cli import entry_point, one_line_hydra_errors
from uav_torchrl.envs import Task
from uav_torchrl.errors import ConfigError, check_bool, check_number, config_scope
from uav_torchrl.evaluate import evaluate_baselines, load_agent
from uav_torchrl.meta import MAML
from uav_torchrl.meta import summary as S
from uav_torchrl.meta.adaptation import (
    ADAPT_REPEAT_STRIDE,
    ADAPT_SEED_OFFSET,
    MAX_REPEATS,
    MAX_RUN_SEED,
    adaptation_curve,
)
from uav_torchrl.utils import tune_allocator

one_line_hydra_errors()  # Hydra's own errors (an unknown key, ...) as one line, exit 2

log = logging.getLogger("uav_torchrl.meta_test")


def run(cfg: DictConfig, output_dir: Path) -> dict | None:
    """Runs the protocol on ``cfg.checkpoint`` and writes its report (returned), then the
    table with ``meta_test.compare``'s reports; with no checkpoint only the table (None)."""
    _validate(cfg)
    report = _meta_test(cfg, output_dir) if cfg.checkpoint else None
    if cfg.meta_test.compare:
        _table(cfg, output_dir, report)
    return report


def _table(cfg: DictConfig, output_dir: Path, report: dict | None) -> None:
    """Writes and logs ``meta_test_table.md``: ``report`` (when given) and the compared files."""
    paths = [Path(p) for p in cfg.meta_test.compare]
    for path in paths:
        if not path.is_file():
            raise ConfigError("meta_test.compare", str(path), "meta_test.json files",
                              "is not a file")  # fmt: skip
    reports = [json.loads(p.read_text()) for p in paths]
    if report is not None:
        paths, reports = [_report_path(cfg, output_dir), *paths], [report, *reports]
    text = S.table(dict(zip(S.labels(paths, reports), reports, strict=True)))
    out = _report_path(cfg, output_dir).with_name("meta_test_table.md")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text + "\n")
    log.info("%s\nwrote %s", text, out)


def _validate(cfg: DictConfig) -> None:
    mt = cfg.meta_test
    if not cfg.checkpoint and not mt.compare:
        allowed = "a train run's dir (or meta_test.compare=[meta_test.json, ...] alone)"
        raise ConfigError("checkpoint", cfg.checkpoint, allowed, "is missing")
    check_number("seed", cfg.seed, 0, MAX_RUN_SEED - 1, integer=True)
    check_number("meta_test.steps", mt.steps, 0, ADAPT_REPEAT_STRIDE, integer=True)
    check_number("meta_test.episodes", mt.episodes, 1, integer=True)
    check_number("meta_test.adapt_seeds", mt.adapt_seeds, 1, MAX_REPEATS, integer=True)
    check_bool("meta_test.deterministic", mt.deterministic)


def _meta_test(cfg: DictConfig, output_dir: Path) -> dict:
    """Loads the checkpoint, adapts ``adapt_seeds`` times, plays the heuristics, writes."""
    torch.manual_seed(cfg.seed)
    mt = cfg.meta_test
    agent, env_cfg, payload = load_agent(Path(cfg.checkpoint), [], cfg.device, cfg.seed)
    saved = payload["config"]["agent"]
    with config_scope("meta_test"):
        tasks = _held_out(agent, saved, mt, instantiate(env_cfg, batch_size=[1]).config)
        setup = _adaptation(agent, saved, mt)
    count, maml = tasks.batch_size[0], setup.pop("maml")
    env = instantiate(env_cfg, batch_size=[count * mt.episodes], seed=cfg.seed, device=cfg.device)
    adapt_env = instantiate(env_cfg, batch_size=[count * setup["trajectories"]],
                            seed=cfg.seed, device=cfg.device)  # fmt: skip
    curves = []
    for repeat in range(mt.adapt_seeds):
        env.set_seed(cfg.seed)  # every repeat plays the same evaluation episodes
        curves.append(adaptation_curve(maml, adapt_env, env, tasks, steps=mt.steps,
                                       deterministic=mt.deterministic, seed=cfg.seed,
                                       repeat=repeat, **setup)[0])  # fmt: skip
    played = evaluate_baselines(env, cfg.seed, mt.episodes * count,
                                planner=mt.get("planner", False))  # the same episodes  # fmt: skip
    report = _report(payload.get("name", "agent"), tasks, curves, played, cfg,
                     setup["trajectories"], maml.alpha)  # fmt: skip
    path = _report_path(cfg, output_dir)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=2))
    episodes = path.with_name(path.stem + "_episodes.json")  # each episode's cost, for pairing
    by_step = [[curve[k]["costs"] for curve in curves] for k in range(mt.steps + 1)]  # [k][r]
    heuristics = {k: v["cost"].tolist() for k, v in played.items()}
    episodes.write_text(json.dumps({"steps": by_step, **heuristics}))
    log.info("%s\nwrote %s and %s", _lines(report), path, episodes)
    return report


def _report(name: str, tasks: Task, curves: list[list[dict]], played: dict, cfg: DictConfig,
            trajectories: int, alpha: float) -> dict:  # fmt: skip
    """The ``meta_test.json`` document (module docstring)."""
    mt, count = cfg.meta_test, tasks.batch_size[0]
    heuristics = {k: S.heuristic_entry(played[k]["cost"], count) for k in S.HEURISTICS
                  if k in played}  # fmt: skip
    heuristics[S.REFERENCE]["speed"] = played[S.REFERENCE]["speed"][0].item()
    reference = heuristics[S.REFERENCE]["per_task"]
    steps = []
    for k in range(mt.steps + 1):
        repeats = [c[k]["costs"] for c in curves]
        start = steps[0]["per_task"] if steps else S.task_means(repeats[0], count)
        steps.append(S.step_entry(k, curves[0][k]["frames"], repeats, count, start, reference))
    protocol = {
        "seed": cfg.seed, "episodes": mt.episodes, "deterministic": mt.deterministic,
        "tasks": S.task_hash(tasks), "count": count, "adapt_seeds": mt.adapt_seeds,
        "trajectories": trajectories, "alpha": alpha,
        "adaptation_seeds": f"{cfg.seed} + {ADAPT_SEED_OFFSET} + {ADAPT_REPEAT_STRIDE} r + k",
    }  # fmt: skip
    return {"method": name, "tasks": count, "protocol": protocol, "steps": steps,
            "heuristics": heuristics}  # fmt: skip


def _lines(report: dict) -> str:
    """The log's summary of a report: one line per ``k`` and per heuristic."""
    p = report["protocol"]
    mode = "deterministic" if p["deterministic"] else "sampled"
    lines = [f"{report['method']}: {mode} cost on {p['count']} held-out tasks ({p['episodes']} "
             f"episodes each, {p['adapt_seeds']} adaptation repeats) after k inner steps of "
             f"{p['trajectories']} trajectories, alpha {p['alpha']}; mean and 95% interval over "
             f"the tasks, the changes paired task by task"]  # fmt: skip
    for s in report["steps"]:
        c, d, h = s["over_tasks"], s["change"], s["vs_greedy_tuned"]
        lines.append(f"  k={s['step']:<3} frames/task={s['frames']:<6} cost {c['mean']:.1f} ± "
                     f"{c['ci95']:.1f}   change {d['mean']:+.1f} ± {d['ci95']:.1f}   "
                     f"- {S.REFERENCE} {h['mean']:+.1f} ± {h['ci95']:.1f}")  # fmt: skip
    for label, entry in report["heuristics"].items():
        c = entry["over_tasks"]
        lines.append(f"  {label} on the same episodes: cost {c['mean']:.1f} ± {c['ci95']:.1f}")
    return "\n".join(lines)


def _report_path(cfg: DictConfig, output_dir: Path) -> Path:
    return Path(cfg.meta_test.output) if cfg.meta_test.output else output_dir / "meta_test.json"


def _held_out(agent, saved: dict, mt: DictConfig, config) -> Task:
    """The agent's held-out tasks, or those the ``meta_test`` options ask for (the agent's
    distribution and stream, MLCADRL's defaults for a CADRL checkpoint, with the options'
    values over them)."""
    given = {k: mt[k] for k in ("count", "seed", "n_min", "n_max") if mt.get(k) is not None}
    if isinstance(agent, MLCADRL) and not given:
        return agent.test_tasks
    return held_out_tasks(config, saved.get("tasks"), {**saved.get("test_tasks", {}), **given})


def agent_alpha(agent, mt: DictConfig) -> float:
    """The inner step size: ``meta_test.alpha``, else the agent's (0.1 for CADRL)."""
    if mt.get("alpha") is not None:
        return mt.alpha
    return agent.maml.alpha if isinstance(agent, MLCADRL) else 0.1


def _adaptation(agent, saved: dict, mt: DictConfig) -> dict:
    """What the inner steps adapt and with which advantages: an MLCADRL agent's own MAML and
    baseline, or a CADRL actor in a MAML with its trained critic as the baseline."""
    alpha = agent_alpha(agent, mt)
    if isinstance(agent, MLCADRL):
        maml, values = agent.maml, agent._values()
        maml.alpha = alpha
        trajectories = mt.trajectories or agent.trajectories
        gamma, lmbda, normalize = agent.gamma, agent.lmbda, agent.normalize
    else:
        maml, net = MAML(agent.actor, alpha=alpha), agent.critic.module
        values = lambda observation: net(observation).squeeze(-1)  # noqa: E731
        trajectories, gamma, lmbda, normalize = (
            mt.trajectories or 5,
            saved["gamma"],
            saved["lmbda"],
            True,
        )
    return {"maml": maml, "values": values, "trajectories": trajectories, "gamma": gamma,
            "lmbda": lmbda, "normalize": normalize}  # fmt: skip


@hydra.main(config_path="conf", config_name="meta_test", version_base="1.3")
@entry_point
def main(cfg: DictConfig) -> None:
    tune_allocator()
    run(cfg, Path(HydraConfig.get().runtime.output_dir))


if __name__ == "__main__":
    main()
