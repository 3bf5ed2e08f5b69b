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


def learning_curve(run_dir: Path, out: Path, metric: str | None = None,
                   train_metric: str | None = None, title: str | None = None,
                   baselines: dict[str, Path] | None = None) -> Path:  # fmt: skip
    """Plots ``metric`` and ``train_metric`` of ``run_dir/metrics.csv`` against frames, with the
    baselines of ``run_dir/baselines.json`` and of ``baselines`` (label -> an ``eval.json``).
    ``None`` picks the run's cost (UAV task) or return (gymnasium task). A missing run dir, a
    run without rows or a metric the run did not log is a ``ValueError`` that lists what there
    is."""
    rows = _rows(run_dir)
    columns = list(dict.fromkeys(k for r in rows for k in r if k not in ("frames", "iteration")))
    metric = _pick("--metric", metric, ("eval/cost", "eval/return"), columns, run_dir)
    train_metric = _pick("--train-metric", train_metric, ("train/cost", "train/return"),
                         columns, run_dir, required=False)  # fmt: skip
    fig, ax = plt.subplots(figsize=(7, 4))
    for key, style in ((train_metric, dict(alpha=0.4, lw=1)), (metric, dict(lw=2, marker="."))):
        points = [(r["frames"], r[key]) for r in rows if key is not None and key in r]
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
    ax.legend()
    return save_figure(fig, ax, out)


def save_figure(fig, ax, out: Path) -> Path:
    """Grid, tight layout and a PNG at ``out`` (its folder made); the figure is closed."""
    ax.grid(alpha=0.3)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def _rows(run_dir: Path) -> list[dict]:
    if not run_dir.is_dir():
        raise ValueError(f"run dir {run_dir} does not exist")
    path = run_dir / "metrics.csv"
    if not path.is_file():
        found = sorted(p.name for p in run_dir.iterdir())
        raise ValueError(f"{run_dir} has no metrics.csv (not a train run dir?); it holds {found}")
    rows = read_rows(path, 10**12)
    if not rows:
        raise ValueError(f"{path} has no rows yet: the run stopped before its first iteration")
    return rows


def _pick(flag: str, given: str | None, defaults: tuple[str, ...], columns: list[str],
          run_dir: Path, required: bool = True) -> str | None:  # fmt: skip
    """``given`` if the run logged it, else the first of ``defaults`` it logged."""
    if given is None:
        given = next((c for c in defaults if c in columns), None)
        if given is not None or not required:
            return given
        raise ValueError(
            f"{run_dir} logged none of {list(defaults)} (no evaluation yet?): pass {flag} with "
            f"one of {columns}"
        )
    if given not in columns:
        raise ValueError(f"{flag} {given!r} was not logged by {run_dir}; available: {columns}")
    return given


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m uav_torchrl.plots")
    sub = parser.add_subparsers(dest="what", required=True)
    lc = sub.add_parser("learning-curve", help="metric against frames of a run dir")
    lc.add_argument("run_dir", type=Path)
    lc.add_argument("--out", type=Path, required=True)
    lc.add_argument("--metric", help="the evaluated metric (default: eval/cost or eval/return)")
    lc.add_argument("--train-metric",
                    help="the training metric (default: train/cost or train/return)")  # fmt: skip
    lc.add_argument("--title")
    lc.add_argument("--baseline", action="append", default=[], metavar="LABEL=EVAL_JSON",
                    help="a horizontal line from an evaluate run's eval.json")  # fmt: skip
    args = parser.parse_args(argv)
    bad = [item for item in args.baseline if "=" not in item]
    if bad:
        parser.error(f"--baseline {bad[0]!r}: expected LABEL=EVAL_JSON")
    extra = {k: Path(v) for k, v in (item.split("=", 1) for item in args.baseline)}
    missing = [str(p) for p in extra.values() if not p.is_file()]
    if missing:
        parser.error(f"--baseline file {missing[0]} does not exist")
    try:
        print(learning_curve(args.run_dir, args.out, args.metric, args.train_metric, args.title,
                             extra))  # fmt: skip
    except ValueError as err:
        parser.error(str(err))


if __name__ == "__main__":
    main()
