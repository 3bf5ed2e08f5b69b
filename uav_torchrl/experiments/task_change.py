"""The task-change experiment (paper Fig. 7) as a Hydra study:
``python -m uav_torchrl.train -m experiment=fig7_task_change [budget=smoke|reduced|default|paper]``,
then ``python -m uav_torchrl.report outputs/experiments/fig7_task_change/<budget>``.

Every method learns a held-out 16-SN task for ``task_change.episodes`` episodes, then the task
switches to a 12-SN layout at new positions for as many more (``task_change.tasks``: both padded
to 20 sensors, drawn from ``env.task_seed`` 101 and 102, outside the meta-training task stream).
A job of the study is one method (``task_change.method``) and one seed:

- ``mlcadrl``: each task starts from the meta-policy (``agent=mlcadrl``,
  ``task_change.meta_iterations``): ``task_change.adapt_steps`` inner steps of K = 5
  trajectories, then CADRL's TRPO fine-tuning from the adapted actor.
- ``tlcadrl``: CADRL trained on the default 20-SN task (``task_change.source_frames``) fine-tuned
  on the first task, its weights carried across the switch.
- ``cadrl``: CADRL from scratch on each task.
- ``cadrl_dr``: domain-randomised CADRL (``agent=cadrl_dr``, as many frames as the
  meta-training), fine-tuned on each task from its pretrained policy.

A job pretrains what its method starts from (in ``<job>/pretrain/``), or starts from a checkpoint
of another study (``task_change.pretrained``: Fig. 7 from ``meta_budget``'s 1000-iteration
checkpoints, ``experiment=fig7_budget``), then fine-tunes with
CADRL's TRPO in batches of 10 whole episodes, evaluated (deterministic, 20 episodes of seed + 1,
the same for every method) before training and after every batch (``<job>/phase<k>/``). It writes
``<job>/task_change.json``: its two curves, its pretraining budget and the AoI heuristics',
random's and (``compare_planner``, on in the study) the planning reference's cost on the same
evaluation episodes. Finished runs are reused and killed ones resumed,
so a study launched again continues where it stopped. The report (:func:`write_report`) puts the
jobs together: ``task_change.json`` (every curve), ``task_change.md`` (the cost 0, 10, 50, 200 and
``episodes`` episodes after the switch, mean and 95% interval over seeds) and the figure.
"""

from __future__ import annotations

import glob
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from hydra.core.hydra_config import HydraConfig
from hydra.utils import instantiate, to_absolute_path
from omegaconf import DictConfig, OmegaConf

from uav_torchrl.envs import default_task
from uav_torchrl.errors import ConfigError, check_choice, check_number
from uav_torchrl.evaluate import BASELINE_NAMES, PLANNER_NAME, evaluate_baselines, load_agent
from uav_torchrl.experiments.common import (
    curve,
    mean_ci,
    meta_frames,
    quoted,
    train,
    train_config,
)
from uav_torchrl.meta.adaptation import adaptation_curve
from uav_torchrl.plots import plt, save_figure
from uav_torchrl.training.checkpoint import load_checkpoint, rng_state, save_checkpoint
from uav_torchrl.training.logging import write_whole
from uav_torchrl.training.resume import checkpoint_path

METHODS = ("mlcadrl", "tlcadrl", "cadrl", "cadrl_dr")
PRETRAINED = ("mlcadrl", "tlcadrl", "cadrl_dr")  # the methods that start from a pretraining
QUIET = ["logger=none", "compare_baselines=false", "trainer.progress=false"]
MARKS = (0, 10, 50, 200)  # episodes after the switch in the table (and the last one)
RESULT = "task_change.json"  # a job's result, in its dir
REFERENCES = {**BASELINE_NAMES, "planner": PLANNER_NAME}  # the simple policies a job plays


def options(cfg: DictConfig) -> dict[str, Any]:
    """The checked ``task_change`` options of a job's config."""
    t = OmegaConf.to_container(cfg.task_change, resolve=True)
    t.pop("budgets", None)
    check_choice("task_change.method", t["method"], METHODS)
    check_number("task_change.adapt_steps", t["adapt_steps"], 1, integer=True)
    check_number("task_change.episodes", t["episodes"], 10 * t["adapt_steps"] + 10, integer=True)
    if t["episodes"] % 10:
        raise ConfigError("task_change.episodes", t["episodes"], "a multiple of 10 (batches of "
                          "10 whole episodes)")  # fmt: skip
    check_number("task_change.meta_iterations", t["meta_iterations"], 1, integer=True)
    check_number("task_change.source_frames", t["source_frames"], 1000, integer=True)
    if len(t["tasks"]) != 2:
        raise ConfigError("task_change.tasks", t["tasks"], "two lists of env overrides (the "
                          "task before the switch and the one after)")  # fmt: skip
    pretrained = t.get("pretrained") or {}
    if not isinstance(pretrained, Mapping):
        raise ConfigError("task_change.pretrained", pretrained, "a mapping of method to "
                          "checkpoint path (null: the method pretrains)")  # fmt: skip
    pretrained = {k: v for k, v in pretrained.items() if v is not None}
    for method, pattern in pretrained.items():
        check_choice("task_change.pretrained", method, PRETRAINED)
        if not isinstance(pattern, str) or not pattern:
            raise ConfigError(f"task_change.pretrained.{method}", pattern, "a checkpoint path "
                              "(a glob; {seed} is the job's seed)")  # fmt: skip
    t["pretrained"] = pretrained
    return t


def pretrained_checkpoint(method: str, pattern: str, seed: int) -> Path:
    """The one checkpoint that ``task_change.pretrained.<method>`` names for ``seed``: the
    pattern with ``{seed}`` filled in, a glob relative to where the study was launched (a
    train run's dir stands for its ``checkpoints/last.pt``)."""
    field = f"task_change.pretrained.{method}"
    try:
        path = pattern.format(seed=seed)
    except (KeyError, IndexError, ValueError) as err:
        raise ConfigError(
            field, pattern, "a path whose only placeholder is {seed}", "has another placeholder"
        ) from err
    if not Path(path).is_absolute():  # relative to the dir the study was launched from
        path = str(Path(glob.escape(to_absolute_path("."))) / path)
    found = sorted(glob.glob(path))
    if len(found) != 1:
        raise ConfigError(field, pattern, "a path or glob that matches one checkpoint ({seed}: "
                          "the job's seed)", f"matches {len(found)} files for seed {seed} "
                          f"({path})")  # fmt: skip
    return checkpoint_path(Path(found[0]))  # a run dir: its checkpoints/last.pt


def pretrained_budget(method: str, checkpoint: Path) -> str:
    """The pretraining budget in words of a ``task_change.pretrained`` checkpoint (as
    :func:`pretrain` words its own)."""
    payload = load_checkpoint(checkpoint)
    frames, iteration = int(payload["frames"]), int(payload["iteration"])
    if method == "mlcadrl":
        return f"{frames / 1e6:g}M frames meta-training ({iteration} meta-iterations)"
    if method == "cadrl_dr":
        return f"{frames / 1e6:g}M frames across tasks"
    return f"{frames / 1e6:g}M frames on the 20-SN task"


def finetune_overrides(seed: int, episodes: int) -> list[str]:
    """CADRL's TRPO on a fixed task, batches of 10 whole episodes, evaluated every batch."""
    return [
        *QUIET, f"seed={seed}", "trainer.num_envs=10", "trainer.frames_per_batch=1000",
        f"trainer.total_frames={episodes * 100}", "trainer.stagger=false",
        "trainer.compile_policy=false", "trainer.eval_interval=1", "trainer.eval_episodes=20",
        "trainer.checkpoint_interval=50", "trainer.eval_at_start=true",
    ]  # fmt: skip


def pretrain(method: str, seed: int, base: Path, meta_iterations: int, source_frames: int,
             extra: Sequence[str],
             pretrained: Mapping[str, str] | None = None) -> tuple[Path | None, str]:  # fmt: skip
    """What ``method`` starts from (the meta-policy, the domain-randomised policy of as many
    frames, the TL source; CADRL: nothing) and its budget in words; a method in
    ``pretrained`` starts from that checkpoint instead of training one."""
    if method == "cadrl":
        return None, "none"
    if pretrained and method in pretrained:
        checkpoint = pretrained_checkpoint(method, pretrained[method], seed)
        return checkpoint, pretrained_budget(method, checkpoint)
    frames = meta_frames(meta_iterations, extra)
    if method == "tlcadrl":
        o, budget = (
            ["agent=cadrl", f"trainer.total_frames={source_frames}"],
            (f"{source_frames / 1e3:g}k frames on the 20-SN task"),
        )
    elif method == "mlcadrl":
        o = ["agent=mlcadrl", f"trainer.total_frames={frames}",
             f"trainer.eval_interval={meta_iterations}"]  # fmt: skip
        budget = f"{frames / 1e6:g}M frames meta-training"
    else:
        o, budget = (
            ["agent=cadrl_dr", f"trainer.total_frames={frames}"],
            (f"{frames / 1e6:g}M frames across tasks"),
        )
    name = "cadrl" if method == "tlcadrl" else method
    return train([*QUIET, f"seed={seed}", *o, *extra], base / method, name), budget


def adapt_meta_policy(meta_run: Path, task: list[str], seed: int, out: Path,
                      steps: int) -> tuple[list, Path]:  # fmt: skip
    """MLCADRL's start on a task: its adaptation curve (episodes 0, 5, 10) on the fine-tuning
    runs' evaluation episodes, and a checkpoint of the adapted actor (with the meta-training's
    critic, when it trained one) to fine-tune from."""
    init = out / "adapted.pt"
    saved = out / "adaptation.json"
    if init.exists() and saved.exists():
        return json.loads(saved.read_text()), init
    agent, _, _ = load_agent(meta_run, task, "cpu", seed)
    cfg = train_config(["agent=mlcadrl", *task])
    eval_env = instantiate(cfg.env, batch_size=[20], seed=seed + 1, device="cpu")
    env_task = default_task(eval_env.config).unsqueeze(0)
    adapt_env = instantiate(cfg.env, batch_size=[agent.trajectories], seed=seed, device="cpu")
    points, params = adaptation_curve(
        agent.maml, adapt_env, eval_env, env_task, trajectories=agent.trajectories,
        steps=steps, gamma=agent.gamma, lmbda=agent.lmbda, values=agent._values(),
        normalize=agent.normalize, seed=seed,
    )  # fmt: skip
    adapted = {k.removeprefix("actor."): v[0] for k, v in params.items()}
    state = {**agent.actor.state_dict(), **adapted}
    modules = {f"actor.{k}": v for k, v in state.items()}
    if agent.baseline == "critic":  # the meta-training's critic starts the fine-tuning's
        modules.update({f"critic.{k}": v for k, v in agent.critic.state_dict().items()})
    out.mkdir(parents=True, exist_ok=True)
    save_checkpoint(init, {
        "iteration": 0, "frames": 0, "rng": rng_state(), "name": "mlcadrl-adapted",
        "agent": {"modules": modules}, "config": {"agent": {"baseline": agent.baseline}},
    })  # fmt: skip
    curve_points = [(p["frames"] / 100, p["metrics"]["cost"]["mean"]) for p in points]
    saved.write_text(json.dumps(curve_points))
    return curve_points, init


def heuristic_costs(seed: int, tasks: Sequence[list[str]],
                    planner: bool = True) -> dict[str, list[float]]:  # fmt: skip
    """The heuristics' (and, with ``planner``, the planning reference's) cost on each task's
    evaluation episodes (those of the fine-tuning runs): ``{"greedy": [task 0, task 1],
    "greedy_tuned": [...], ...}``."""
    out: dict[str, list[float]] = {}
    for task in tasks:
        env = instantiate(train_config(["agent=cadrl", *task]).env, batch_size=[20], device="cpu")
        for label, metrics in evaluate_baselines(env, seed + 1, 20, planner=planner).items():
            out.setdefault(label, []).append(metrics["cost"].double().mean().item())
    return out


def job(cfg: DictConfig) -> float:
    """A job of the study in the Hydra job's run dir (``job`` of the study's config, which the
    train entry point runs): :func:`run_job`; returns the cost after the switch."""
    return run_job(cfg, Path(HydraConfig.get().runtime.output_dir))["objective"]


def run_job(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """One job of the study (``task_change.method`` at ``seed``): its pretraining, both phases
    and the heuristics on the same episodes; writes and returns ``<run_dir>/task_change.json``
    (a finished job's is read back)."""
    t, seed = options(cfg), int(cfg.seed)
    path = run_dir / RESULT
    if path.is_file():
        return json.loads(path.read_text())
    method, episodes, extra = t["method"], t["episodes"], list(t["overrides"])
    source, budget = pretrain(method, seed, run_dir / "pretrain", t["meta_iterations"],
                              t["source_frames"], extra, t["pretrained"])  # fmt: skip
    curves, carried = [], source
    for phase, task in enumerate(t["tasks"]):
        base = run_dir / f"phase{phase}"
        tune = [*finetune_overrides(seed, episodes), *task, *extra]
        if method == "mlcadrl":
            start, init = adapt_meta_policy(source, task, seed, base / "adapted", t["adapt_steps"])
            offset = start[-1][0]
            ml = [*tune, "agent=tlcadrl", f"agent.init_from={quoted(init)}",
                  f"trainer.total_frames={int((episodes - offset) * 100)}"]  # fmt: skip
            tuned = curve(train(ml, base / "run", "mlcadrl"))
            curves.append(start + [(e + offset, c) for e, c in tuned[1:]])
        elif method == "cadrl":
            curves.append(curve(train([*tune, "agent=cadrl"], base / "run", "cadrl")))
        else:  # tlcadrl carries its weights across the switch; cadrl_dr restarts from its own
            start = [*tune, "agent=tlcadrl", f"agent.init_from={quoted(carried)}"]
            run = train(start, base / "run", method)
            curves.append(curve(run))
            carried = run if method == "tlcadrl" else source
    result = {"method": method, "seed": seed, "episodes": episodes, "budget": budget,
              "curves": curves,
              "heuristics": heuristic_costs(seed, t["tasks"], bool(cfg.compare_planner)),
              "objective": curves[-1][-1][1]}  # fmt: skip
    if method in t["pretrained"]:  # which checkpoint the job started from
        result["pretrained"] = str(source)
    write_whole(path, json.dumps(result, indent=1))  # a study launched again reads it
    return result


def cost_at(points: list[tuple[float, float]], episodes: float) -> float:
    """The cost of the last evaluation at or before ``episodes``."""
    return [c for e, c in points if e <= episodes + 1e-9][-1]


def table(results: dict[int, dict], episodes: int, budgets: dict[str, str],
          heuristics: dict[int, dict[str, list[float]]]) -> str:  # fmt: skip
    """The markdown table of the cost after the switch (mean ± 95% interval over seeds), with
    the heuristics' cost on the same evaluation episodes of the second task."""
    marks = (*(m for m in MARKS if m < episodes), episodes)
    head = " | ".join(f"{m} episodes" for m in marks)
    lines = [f"| method | pretraining | {head} |", "|---|---|" + "---:|" * len(marks)]
    for method in next(iter(results.values())):
        cells = []
        for mark in marks:
            mean, half = mean_ci([cost_at(r[method][1], mark) for r in results.values()])
            cells.append(f"{mean:.1f} ± {half:.1f}")
        lines.append(f"| {method} | {budgets[method]} | " + " | ".join(cells) + " |")
    for label, name in REFERENCES.items():
        if not all(label in h for h in heuristics.values()):  # not played (or before it existed)
            continue
        mean, half = mean_ci([h[label][1] for h in heuristics.values()])
        lines.append(f"| {name} | none | " + " | ".join([f"{mean:.1f} ± {half:.1f}"] * len(marks))
                     + " |")  # fmt: skip
    return "\n".join(lines)


def figure(results: dict[int, dict], episodes: int, path: Path,
           heuristics: dict[int, dict[str, list[float]]]) -> None:  # fmt: skip
    """Cost against episodes (both tasks), mean and 95% interval over seeds per method; the AoI
    heuristic's mean cost on each task dashed, at full speed and at its best speed, and the
    planning reference's where the jobs played it."""
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for i, method in enumerate(next(iter(results.values()))):
        for phase in (0, 1):
            grid = [e for e, _ in next(iter(results.values()))[method][phase]]
            stats = [mean_ci([cost_at(r[method][phase], x) for r in results.values()])
                     for x in grid]  # fmt: skip
            x = [g + phase * episodes for g in grid]
            mean = [m for m, _ in stats]
            ax.plot(x, mean, color=f"C{i}", lw=1.5, label=method if phase == 0 else None)
            ax.fill_between(x, [m - h for m, h in stats], [m + h for m, h in stats],
                            color=f"C{i}", alpha=0.2)  # fmt: skip
    for label, style in (("greedy", "--"), ("greedy_tuned", ":"), ("planner", "-.")):
        if not all(label in h for h in heuristics.values()):
            continue
        for phase in (0, 1):
            mean = mean_ci([h[label][phase] for h in heuristics.values()])[0]
            ax.hlines(mean, phase * episodes, (phase + 1) * episodes, colors="k", linestyles=style,
                      lw=1, label=REFERENCES[label] if phase == 0 else None)  # fmt: skip
    ax.axvline(episodes, color="k", ls=":", lw=1)
    ax.set_xlabel("episodes (16-SN task, then 12-SN task at new positions)")
    ax.set_ylabel("deterministic cost (20 evaluation episodes)")
    ax.set_title(f"Task change at episode {episodes}: mean and 95% interval over "
                 f"{len(results)} seeds")  # fmt: skip
    ax.legend()
    save_figure(fig, ax, path)


def jobs(study: Path) -> list[Path]:
    """The job dirs of a task-change study (those holding a job's ``task_change.json``; not
    the report's, which a report run again would otherwise read as a job)."""
    candidates = [study] if (study / RESULT).is_file() else study.glob(f"*/{RESULT}")
    return sorted(p.parent for p in candidates if _is_job_result(p))


def _is_job_result(path: Path) -> bool:
    try:
        result = json.loads(path.read_text())
    except ValueError as e:  # not this study's (a job's result is written whole)
        raise ValueError(f"{path} is not a task-change result ({e}); delete it and launch the "
                         "study again to redo that job's result") from None  # fmt: skip
    return isinstance(result, dict) and "method" in result


def write_report(dirs: Sequence[Path], out: Path) -> dict[str, Path]:
    """The study's ``task_change.json`` (every curve), ``task_change.md`` and figure under
    ``out``, from its jobs' results; every method must have the same seeds and episodes."""
    found = [json.loads((job / RESULT).read_text()) for d in dirs for job in jobs(d)]
    if not found:
        raise ValueError(f"no {RESULT} under {[str(d) for d in dirs]}")
    by_method: dict[str, dict[int, dict]] = {}
    for job in found:
        by_method.setdefault(job["method"], {})[job["seed"]] = job
    seeds = {m: sorted(r) for m, r in by_method.items()}
    episodes = {job["episodes"] for job in found}
    if len(episodes) > 1 or len({tuple(s) for s in seeds.values()}) > 1:
        raise ValueError(f"the jobs differ: episodes {sorted(episodes)}, seeds per method {seeds}")
    (episodes,) = episodes
    methods = [m for m in METHODS if m in by_method]
    results = {s: {m: by_method[m][s]["curves"] for m in methods}
               for s in next(iter(seeds.values()))}  # fmt: skip
    heuristics = {s: by_method[methods[0]][s]["heuristics"] for s in results}
    budgets = {m: next(iter(by_method[m].values()))["budget"] for m in methods}
    out.mkdir(parents=True, exist_ok=True)
    summary = {"episodes": episodes, "seeds": sorted(results), "budgets": budgets,
               "curves": {str(s): r for s, r in results.items()},
               "heuristics": {str(s): h for s, h in heuristics.items()}}  # fmt: skip
    (out / RESULT).write_text(json.dumps(summary, indent=1))
    (out / "task_change.md").write_text(table(results, episodes, budgets, heuristics) + "\n")
    figure(results, episodes, out / "fig7_task_change.png", heuristics)
    return {"json": out / RESULT, "table": out / "task_change.md",
            "figure": out / "fig7_task_change.png"}  # fmt: skip
