"""The task-change experiment (paper Fig. 7): ``python -m uav_torchrl.experiments.task_change
[--seeds 0 1 2] [--out outputs/task_change] [--episodes 1500]``.

Every method learns a held-out 16-SN task for ``episodes`` episodes, then the task switches to
a 12-SN layout at new positions for as many more (both padded to 20 sensors, drawn from
``env.task_seed`` 101 and 102, outside the meta-training task stream):

- ``mlcadrl``: each task starts from the meta-policy (``agent=mlcadrl``, default budget): 2 inner
  steps of K = 5 trajectories (10 episodes), then CADRL's TRPO fine-tuning from the adapted
  actor.
- ``tlcadrl``: CADRL trained on the default 20-SN task (``make train``'s budget) fine-tuned on
  the first task, its weights carried across the switch.
- ``cadrl``: CADRL from scratch on each task.
- ``cadrl_dr``: domain-randomised CADRL (``agent=cadrl_dr``, as many frames as the
  meta-training), fine-tuned on each task from its pretrained policy.

Fine-tuning is CADRL's TRPO with batches of 10 whole episodes, evaluated (deterministic, 20
episodes of seed + 1, the same for every method) before training and after every batch. Writes
``<out>/task_change.json`` (every curve), ``task_change.md`` (the table of the cost 0, 10, 50,
200 and ``episodes`` episodes after the switch, mean and 95% interval over seeds, with each
method's pretraining budget, and the AoI heuristic's and random's cost on the same evaluation
episodes) and the figure ``--figure``. Finished runs are reused, so an
interrupted study continues where it stopped.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hydra.utils import instantiate

from uav_torchrl.agents.heuristics import BASELINE_NAMES, evaluate_baselines
from uav_torchrl.envs import default_task
from uav_torchrl.evaluate import load_agent
from uav_torchrl.experiments.common import (
    curve,
    mean_ci,
    meta_frames,
    study_errors,
    train,
    train_config,
)
from uav_torchrl.meta.adaptation import adaptation_curve
from uav_torchrl.training.checkpoint import rng_state, save_checkpoint

METHODS = ("mlcadrl", "tlcadrl", "cadrl", "cadrl_dr")
TASKS = (["env.n_sensors=16", "env.max_sensors=20", "env.task_seed=101"],
         ["env.n_sensors=12", "env.max_sensors=20", "env.task_seed=102"])  # fmt: skip
QUIET = ["logger=none", "compare_baselines=false", "trainer.progress=false"]
ADAPT_STEPS = 2  # MLCADRL's inner steps on a new task (K = 5 trajectories each)
MARKS = (0, 10, 50, 200)  # episodes after the switch in the table (and the last one)


def finetune_overrides(seed: int, episodes: int) -> list[str]:
    """CADRL's TRPO on a fixed task, batches of 10 whole episodes, evaluated every batch."""
    return [
        *QUIET, f"seed={seed}", "trainer.num_envs=10", "trainer.frames_per_batch=1000",
        f"trainer.total_frames={episodes * 100}", "trainer.stagger=false",
        "trainer.compile_policy=false", "trainer.eval_interval=1", "trainer.eval_episodes=20",
        "trainer.checkpoint_interval=50", "trainer.eval_at_start=true",
    ]  # fmt: skip


def pretrain(seed: int, out: Path, meta_iterations: int, source_frames: int,
             extra: list[str]) -> dict[str, Path]:  # fmt: skip
    """The meta-policy, the domain-randomised policy (as many frames) and the TL source."""
    base = out / f"seed{seed}" / "pretrain"
    frames = meta_frames(meta_iterations, extra)
    meta = ["agent=mlcadrl", f"trainer.total_frames={frames}",
            f"trainer.eval_interval={meta_iterations}"]  # fmt: skip
    runs = {
        "mlcadrl": (meta, "mlcadrl"),
        "cadrl_dr": (["agent=cadrl_dr", f"trainer.total_frames={frames}"], "cadrl_dr"),
        "source": (["agent=cadrl", f"trainer.total_frames={source_frames}"], "cadrl"),
    }
    return {key: train([*QUIET, f"seed={seed}", *o, *extra], base / key, name)
            for key, (o, name) in runs.items()}  # fmt: skip


def adapt_meta_policy(meta_run: Path, task: list[str], seed: int,
                      out: Path) -> tuple[list, Path]:  # fmt: skip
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
        steps=ADAPT_STEPS, gamma=agent.gamma, lmbda=agent.lmbda, values=agent._values(),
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


def heuristic_costs(seed: int) -> dict[str, list[float]]:
    """The heuristics' cost on each task's evaluation episodes (those of the
    fine-tuning runs): ``{"greedy": [task 0, task 1], "greedy_tuned": [...], ...}``."""
    out: dict[str, list[float]] = {}
    for task in TASKS:
        env = instantiate(train_config(["agent=cadrl", *task]).env, batch_size=[20], device="cpu")
        for label, metrics in evaluate_baselines(env, seed + 1, 20).items():
            out.setdefault(label, []).append(metrics["cost"].double().mean().item())
    return out


def run_seed(seed: int, out: Path, episodes: int, meta_iterations: int, source_frames: int,
             extra: list[str]) -> dict:  # fmt: skip
    """Every method's two phases for one seed: ``{method: [phase curve, phase curve]}``."""
    sources = pretrain(seed, out, meta_iterations, source_frames, extra)
    curves: dict[str, list] = {m: [] for m in METHODS}
    carried = sources["source"]
    for phase, task in enumerate(TASKS):
        base = out / f"seed{seed}" / f"phase{phase}"
        tune = [*finetune_overrides(seed, episodes), *task, *extra]
        start, init = adapt_meta_policy(sources["mlcadrl"], task, seed, base / "mlcadrl")
        offset = start[-1][0]
        ml = [*tune, "agent=tlcadrl", f"agent.init_from={init}",
              f"trainer.total_frames={int((episodes - offset) * 100)}"]  # fmt: skip
        ml_curve = curve(train(ml, base / "mlcadrl" / "run", "mlcadrl"))
        curves["mlcadrl"].append(start + [(e + offset, c) for e, c in ml_curve[1:]])
        tl = train([*tune, "agent=tlcadrl", f"agent.init_from={carried}"], base / "tlcadrl",
                   "tlcadrl")  # fmt: skip
        curves["tlcadrl"].append(curve(tl))
        carried = tl  # its weights cross the switch
        curves["cadrl"].append(curve(train([*tune, "agent=cadrl"], base / "cadrl", "cadrl")))
        dr = [*tune, "agent=tlcadrl", f"agent.init_from={sources['cadrl_dr']}"]
        curves["cadrl_dr"].append(curve(train(dr, base / "cadrl_dr", "cadrl_dr")))
    return curves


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
    for method in METHODS:
        cells = []
        for mark in marks:
            mean, half = mean_ci([cost_at(r[method][1], mark) for r in results.values()])
            cells.append(f"{mean:.1f} ± {half:.1f}")
        lines.append(f"| {method} | {budgets[method]} | " + " | ".join(cells) + " |")
    for label, name in BASELINE_NAMES.items():
        if not all(label in h for h in heuristics.values()):  # a result from before it existed
            continue
        mean, half = mean_ci([h[label][1] for h in heuristics.values()])
        lines.append(f"| {name} | none | " + " | ".join([f"{mean:.1f} ± {half:.1f}"] * len(marks))
                     + " |")  # fmt: skip
    return "\n".join(lines)


def figure(results: dict[int, dict], episodes: int, path: Path,
           heuristics: dict[int, dict[str, list[float]]]) -> None:  # fmt: skip
    """Cost against episodes (both tasks), mean and 95% interval over seeds per method; the AoI
    heuristic's mean cost on each task dashed, at full speed and at its best speed."""
    from uav_torchrl.plots import plt, save_figure  # the Agg backend

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for i, method in enumerate(METHODS):
        for phase in (0, 1):
            grid = [e for e, _ in next(iter(results.values()))[method][phase]]
            stats = [mean_ci([cost_at(r[method][phase], x) for r in results.values()])
                     for x in grid]  # fmt: skip
            x = [g + phase * episodes for g in grid]
            mean = [m for m, _ in stats]
            ax.plot(x, mean, color=f"C{i}", lw=1.5, label=method if phase == 0 else None)
            ax.fill_between(x, [m - h for m, h in stats], [m + h for m, h in stats],
                            color=f"C{i}", alpha=0.2)  # fmt: skip
    for label, style in (("greedy", "--"), ("greedy_tuned", ":")):
        for phase in (0, 1):
            mean = mean_ci([h[label][phase] for h in heuristics.values()])[0]
            ax.hlines(mean, phase * episodes, (phase + 1) * episodes, colors="k", linestyles=style,
                      lw=1, label=BASELINE_NAMES[label] if phase == 0 else None)  # fmt: skip
    ax.axvline(episodes, color="k", ls=":", lw=1)
    ax.set_xlabel("episodes (16-SN task, then 12-SN task at new positions)")
    ax.set_ylabel("deterministic cost (20 evaluation episodes)")
    ax.set_title(f"Task change at episode {episodes}: mean and 95% interval over "
                 f"{len(results)} seeds")  # fmt: skip
    ax.legend()
    save_figure(fig, ax, path)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m uav_torchrl.experiments.task_change")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--out", type=Path, default=Path("outputs/task_change"))
    parser.add_argument("--episodes", type=int, default=1500, help="episodes per task")
    parser.add_argument(
        "--meta-iterations",
        type=int,
        default=300,
        help="MLCADRL's meta-training budget (DR-CADRL gets as many frames)",
    )
    parser.add_argument(
        "--source-frames",
        type=int,
        default=300000,
        help="TLCADRL's training on its source task (make train's budget)",
    )
    parser.add_argument("--figure", type=Path, default=Path("docs/figures/fig7_task_change.png"))
    parser.add_argument(
        "overrides",
        nargs="*",
        help="config overrides for every run (key=value; after -- when they follow --seeds)",
    )
    args = parser.parse_args(argv)
    if args.episodes % 10 or args.episodes <= 10 * ADAPT_STEPS:
        parser.error(f"--episodes {args.episodes}: a multiple of 10 above {10 * ADAPT_STEPS}")
    with study_errors(parser.prog):
        report(args)


def report(args: argparse.Namespace) -> None:
    """Runs (or reuses) every seed's runs and writes the curves, the table and the figure."""
    results = {s: run_seed(s, args.out, args.episodes, args.meta_iterations,
                           args.source_frames, args.overrides) for s in args.seeds}  # fmt: skip
    frames = meta_frames(args.meta_iterations, args.overrides)
    budgets = {"mlcadrl": f"{frames / 1e6:g}M frames meta-training",
               "cadrl_dr": f"{frames / 1e6:g}M frames across tasks",
               "tlcadrl": f"{args.source_frames / 1e3:g}k frames on the 20-SN task",
               "cadrl": "none"}  # fmt: skip
    heuristics = {s: heuristic_costs(s) for s in args.seeds}
    summary = {"episodes": args.episodes, "seeds": args.seeds, "budgets": budgets,
               "curves": {str(s): r for s, r in results.items()},
               "heuristics": {str(s): h for s, h in heuristics.items()}}  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "task_change.json").write_text(json.dumps(summary, indent=1))
    text = table(results, args.episodes, budgets, heuristics)
    (args.out / "task_change.md").write_text(text + "\n")
    figure(results, args.episodes, args.figure, heuristics)
    print(text)
    print(f"wrote {args.out / 'task_change.json'}, {args.out / 'task_change.md'}, {args.figure}")


if __name__ == "__main__":
    main()
