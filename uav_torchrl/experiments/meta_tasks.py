"""The number of tasks per meta-iteration (paper Fig. 6): ``python -m
uav_torchrl.experiments.meta_tasks [--tasks 5 10 15 20] [--seeds 0 1 2] [--meta-iterations 100]``.

Meta-trains MLCADRL with ``I`` tasks per meta-iteration (everything else the default config)
for the same number of meta-iterations, and reports the final cost on the held-out tasks after
adaptation (and before it), and the meta-training wall-clock. Writes ``<out>/meta_tasks.json``,
``meta_tasks.md`` (mean and 95% interval over seeds) and the figure ``--figure``; finished runs
are reused.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from uav_torchrl.experiments.common import mean_ci, meta_frames, study_errors, train
from uav_torchrl.training.logging import read_rows

QUIET = ["logger=none", "compare_baselines=false", "trainer.progress=false"]


def run(tasks: int, seed: int, iterations: int, out: Path) -> dict[str, float]:
    """One meta-training; its final adapted and unadapted cost and its wall-clock (s)."""
    frames = meta_frames(iterations, [f"agent.tasks_per_iteration={tasks}"])
    overrides = [
        *QUIET,
        "agent=mlcadrl",
        f"seed={seed}",
        f"agent.tasks_per_iteration={tasks}",
        f"trainer.total_frames={frames}",
        f"trainer.eval_interval={iterations}",
    ]
    run_dir = train(overrides, out / f"I{tasks}" / f"seed{seed}", "mlcadrl")
    report = json.loads((run_dir / "eval.json").read_text())["metrics"]
    rows = read_rows(run_dir / "metrics.csv", 10**12)
    return {"cost": report["cost"]["mean"], "cost_unadapted": report["cost_unadapted"]["mean"],
            "seconds": sum(r["time/collect"] + r["time/update"] for r in rows)}  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m uav_torchrl.experiments.meta_tasks")
    parser.add_argument("--tasks", type=int, nargs="+", default=[5, 10, 15, 20])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--meta-iterations", type=int, default=100)
    parser.add_argument("--out", type=Path, default=Path("outputs/meta_tasks"))
    parser.add_argument("--figure", type=Path, default=Path("docs/figures/fig6_meta_tasks.png"))
    args = parser.parse_args(argv)
    with study_errors(parser.prog):
        results = {i: [run(i, s, args.meta_iterations, args.out) for s in args.seeds]
                   for i in args.tasks}  # fmt: skip
    lines = ["| I | cost after adaptation | cost before adaptation | meta-training time (s) |",
             "|---:|---:|---:|---:|"]  # fmt: skip
    for i, rs in results.items():
        cells = [mean_ci([r[k] for r in rs]) for k in ("cost", "cost_unadapted", "seconds")]
        lines.append(f"| {i} | " + " | ".join(f"{m:.1f} ± {h:.1f}" for m, h in cells) + " |")
    text = "\n".join(lines)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "meta_tasks.json").write_text(json.dumps(
        {"meta_iterations": args.meta_iterations, "seeds": args.seeds,
         "runs": {str(i): rs for i, rs in results.items()}}, indent=1))  # fmt: skip
    (args.out / "meta_tasks.md").write_text(text + "\n")
    figure(results, args.figure, args.meta_iterations)
    print(text)


def figure(results: dict[int, list[dict]], path: Path, iterations: int) -> None:
    """Final cost (solid) and meta-training time (dashed) against ``I``, mean and 95%
    interval over seeds."""
    from uav_torchrl.plots import plt, save_figure  # the Agg backend

    xs = sorted(results)
    fig, ax = plt.subplots(figsize=(6.5, 4))
    twin = ax.twinx()
    for axis, key, style, label in ((ax, "cost", "-o", "cost after adaptation"),
                                    (ax, "cost_unadapted", ":o", "cost before adaptation"),
                                    (twin, "seconds", "--s", "meta-training time")):  # fmt: skip
        stats = [mean_ci([r[key] for r in results[x]]) for x in xs]
        axis.errorbar(xs, [m for m, _ in stats], yerr=[h for _, h in stats], fmt=style,
                      capsize=3, label=label, color="C2" if axis is twin else None)  # fmt: skip
    ax.set_xlabel("tasks per meta-iteration I")
    ax.set_ylabel("deterministic cost on held-out tasks")
    twin.set_ylabel("meta-training time (s)")
    ax.set_title(f"MLCADRL after {iterations} meta-iterations (95% intervals over seeds)")
    handles = ax.get_legend_handles_labels()[0] + twin.get_legend_handles_labels()[0]
    ax.legend(handles=handles, fontsize=8)
    save_figure(fig, ax, path)


if __name__ == "__main__":
    main()
