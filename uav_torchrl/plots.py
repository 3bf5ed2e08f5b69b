"""Figures from run dirs: ``python -m uav_torchrl.plots learning-curve RUN_DIR --out FILE.png``.

The learning curve shows the evaluated metric (default ``eval/cost``) and the training-episode
metric against collected frames, with the baselines of ``RUN_DIR/baselines.json`` (written by
the train entry point) as horizontal lines.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from uav_torchrl.training.logging import read_rows


def learning_curve(run_dir: Path, out: Path, metric: str = "eval/cost",
                   train_metric: str = "train/cost", title: str | None = None,
                   baselines: dict[str, Path] | None = None) -> Path:  # fmt: skip
    """Plots ``metric`` and ``train_metric`` of ``run_dir/metrics.csv`` against frames, with the
    baselines of ``run_dir/baselines.json`` and of ``baselines`` (label -> an ``eval.json``)."""
    rows = read_rows(run_dir / "metrics.csv", 10**12)
    if not rows:
        raise ValueError(f"{run_dir / 'metrics.csv'} has no rows")
    fig, ax = plt.subplots(figsize=(7, 4))
    for key, style in ((train_metric, dict(alpha=0.4, lw=1)), (metric, dict(lw=2, marker="."))):
        points = [(r["frames"], r[key]) for r in rows if key in r]
        if points:
            ax.plot(*zip(*points, strict=True), label=key, **style)
    name = metric.split("/", 1)[-1]
    lines = {}
    if (run_dir / "baselines.json").exists():
        lines.update(json.loads((run_dir / "baselines.json").read_text()))
    for label, path in (baselines or {}).items():
        lines[label] = json.loads(Path(path).read_text())["metrics"]
    for i, (label, metrics) in enumerate(lines.items()):
        if name in metrics:
            ax.axhline(metrics[name]["mean"], ls="--", color=f"C{i + 2}", label=label)
    ax.set_xlabel("collected frames")
    ax.set_ylabel(name)
    ax.set_title(title or run_dir.name)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m uav_torchrl.plots")
    sub = parser.add_subparsers(dest="what", required=True)
    lc = sub.add_parser("learning-curve", help="metric against frames of a run dir")
    lc.add_argument("run_dir", type=Path)
    lc.add_argument("--out", type=Path, required=True)
    lc.add_argument("--metric", default="eval/cost")
    lc.add_argument("--train-metric", default="train/cost")
    lc.add_argument("--title")
    lc.add_argument("--baseline", action="append", default=[], metavar="LABEL=EVAL_JSON",
                    help="a horizontal line from an evaluate run's eval.json")  # fmt: skip
    args = parser.parse_args(argv)
    extra = dict(item.split("=", 1) for item in args.baseline)
    print(learning_curve(args.run_dir, args.out, args.metric, args.train_metric, args.title,
                         {k: Path(v) for k, v in extra.items()}))  # fmt: skip


if __name__ == "__main__":
    main()
