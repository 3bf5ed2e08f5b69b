"""Figures from run dirs: ``python -m uav_torchrl.plots learning-curve RUN_DIR --out FILE.png``,
``python -m uav_torchrl.plots curves --run LABEL=DIR ... --out FILE.png [--x minutes]`` and
``python -m uav_torchrl.plots meta-budget --point LABEL@BUDGET=META_TEST_JSON ... --out FILE.png``
(the meta-test against the meta-training budget: :mod:`uav_torchrl.meta.budget`).

The learning curve shows the evaluated metric (default ``eval/cost``) and the training-episode
metric against collected frames, with the baselines of ``RUN_DIR/baselines.json`` (written by
the train entry point) as horizontal lines. ``curves`` puts several agents in one figure (the
paper's Fig. 3): per label the mean and 95% interval over its runs (a run dir, or a multirun
dir whose job folders are its seeds; runs that differ beyond the seed are refused), and the
heuristics of the runs' ``baselines.json``; ``--x minutes`` puts training wall-clock on the x axis.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from uav_torchrl.training.evaluation import mean_ci
from uav_torchrl.training.logging import read_rows
from uav_torchrl.training.run_names import overrides_of, run_dirs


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


def mean_curve(dirs: list[Path], metric: str,
               x: str = "frames") -> tuple[list[tuple[float, float, float]], int]:  # fmt: skip
    """``[(x, mean, 95% half-width)]`` of ``metric`` over the runs ``dirs`` at the frames every
    one of them logged it, and the number of runs; ``x`` is the frames or, with
    ``x="minutes"``, the runs' mean training wall-clock at those frames (:func:`minutes`)."""
    runs = [{r["frames"]: r for r in _rows(d) if metric in r} for d in dirs]
    frames = sorted(set.intersection(*(set(r) for r in runs)))
    if not frames:
        raise ValueError(f"the runs {[str(d) for d in dirs]} logged no {metric} at common frames")
    clocks = [minutes(_rows(d)) for d in dirs]
    points = []
    for f in frames:
        where = f if x == "frames" else sum(c[f] for c in clocks) / len(clocks)
        points.append((where, *mean_ci([r[f][metric] for r in runs])))
    return points, len(runs)


def minutes(rows: list[dict]) -> dict[int, float]:
    """Training wall-clock in minutes at each logged frame count: ``time/elapsed`` (the loop's
    clock) plus the warm start's ``warm_start/seconds`` (played before the loop, and its row's
    own time)."""
    warm = next((r["warm_start/seconds"] for r in rows if "warm_start/seconds" in r), 0.0)
    return {r["frames"]: (r.get("time/elapsed", 0.0) + warm) / 60 for r in rows}


X_LABELS = {"frames": "collected frames", "minutes": "training minutes (this machine)"}


def curves(groups: dict[str, list[Path]], out: Path, metric: str = "eval/cost",
           title: str | None = None, pdf: bool = False, x: str = "frames",
           log_x: bool = False, ylim: tuple[float, float] | None = None) -> Path:  # fmt: skip
    """``metric`` against frames (or, ``x="minutes"``, training wall-clock), one line per label
    (its run dirs are the seeds): the mean at the frames all of them logged, shaded by the 95%
    interval of the mean (Student's t); the heuristics (and the planner) of every run's
    ``baselines.json`` averaged over the runs, dashed. With ``pdf`` a PDF beside the PNG, with
    ``log_x`` a logarithmic x axis (runs of a few minutes beside runs of half an hour)."""
    if x not in X_LABELS:
        raise ValueError(f"--x {x!r}: allowed {sorted(X_LABELS)}")
    fig, ax = plt.subplots(figsize=(7, 4))
    heuristics: dict[str, list[float]] = {}
    name = metric.split("/", 1)[-1]
    for label, runs in groups.items():
        same_config(label, runs)
    for i, (label, runs) in enumerate(groups.items()):
        points, n = mean_curve(runs, metric, x)
        where, mean, half = zip(*points, strict=True)
        ax.plot(where, mean, color=f"C{i}", lw=2, label=f"{label} (n={n})")
        ax.fill_between(where, [m - h for m, h in zip(mean, half, strict=True)],
                        [m + h for m, h in zip(mean, half, strict=True)], color=f"C{i}",
                        alpha=0.2)  # fmt: skip
        for d in runs:
            if (d / "baselines.json").exists():
                for h, m in json.loads((d / "baselines.json").read_text()).items():
                    if name in m:
                        heuristics.setdefault(h, []).append(m[name]["mean"])
    for j, (label, values) in enumerate(heuristics.items()):
        ax.axhline(sum(values) / len(values), ls="--", color=f"C{len(groups) + j}", label=label)
    ax.set_xlabel(X_LABELS[x])
    if log_x:
        ax.set_xscale("log")
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.set_ylabel(name)
    ax.set_title(title or f"{name} against {X_LABELS[x].split(' (')[0]}")
    ax.legend(fontsize=8)
    return save_figure(fig, ax, out, pdf)


def same_config(label: str, runs: list[Path]) -> None:
    """Raises a ``ValueError`` naming the keys in which the runs of one curve differ beyond the
    seed (their ``.hydra/overrides.yaml``, as ``report`` labels runs): a curve averages seeds
    of one configuration, never, say, a study's TRPO and PPO jobs. Runs without Hydra's record
    are taken as they are."""
    configs = [set(overrides_of(d)[0]) for d in runs if (d / ".hydra" / "overrides.yaml").is_file()]
    if len({frozenset(c) for c in configs}) < 2:
        return
    common = set.intersection(*configs)
    keys = sorted({o.lstrip("+~").partition("=")[0] for c in configs for o in c - common})
    raise ValueError(
        f"--run {label}: its runs differ beyond the seed in {keys}; give each configuration its "
        "own --run LABEL=DIR (python -m uav_torchrl.report labels them by their overrides)"
    )


def save_figure(fig, ax, out: Path, pdf: bool = False) -> Path:
    """Grid, tight layout and a PNG at ``out`` (its folder made), with ``pdf`` a PDF beside it;
    the figure is closed."""
    ax.grid(alpha=0.3)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    if pdf:
        fig.savefig(out.with_suffix(".pdf"))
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
    cv = sub.add_parser("curves", help="several agents' mean curves over seeds in one figure")
    cv.add_argument("--run", action="append", required=True, metavar="LABEL=DIR",
                    help="a run dir or a multirun dir (its job folders are the seeds)")  # fmt: skip
    cv.add_argument("--out", type=Path, required=True)
    cv.add_argument("--metric", default="eval/cost")
    cv.add_argument("--x", default="frames", choices=sorted(X_LABELS),
                    help="the x axis: collected frames or training wall-clock minutes")  # fmt: skip
    cv.add_argument("--log-x", action="store_true", help="a logarithmic x axis")
    cv.add_argument("--ylim", type=float, nargs=2, metavar=("LOW", "HIGH"),
                    help="the y axis' range (e.g. to show the last percent)")  # fmt: skip
    cv.add_argument("--title")
    mb = sub.add_parser("meta-budget", help="the meta-test's costs against the training budget")
    mb.add_argument("--point", action="append", required=True, metavar="LABEL@BUDGET=JSON",
                    help="one training seed's meta_test.json (repeat per seed)")  # fmt: skip
    mb.add_argument("--out", type=Path, required=True, help="the PNG (its table: the .md)")
    mb.add_argument("--x-label", default="meta-training budget (meta-iterations)")
    mb.add_argument("--linear-x", action="store_true", help="a linear x axis (default: log)")
    args = parser.parse_args(argv)
    if args.what == "curves":
        _curves_main(parser, args)
        return
    if args.what == "meta-budget":
        _meta_budget_main(parser, args)
        return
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


def _curves_main(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    bad = [item for item in args.run if "=" not in item]
    if bad:
        parser.error(f"--run {bad[0]!r}: expected LABEL=DIR")
    try:
        groups = {k: run_dirs(Path(v)) for k, v in (item.split("=", 1) for item in args.run)}
        print(curves(groups, args.out, args.metric, args.title, x=args.x, log_x=args.log_x,
                     ylim=args.ylim))  # fmt: skip
    except ValueError as err:
        parser.error(str(err))


def _meta_budget_main(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    from uav_torchrl.meta import budget

    try:  # a ConfigError (reports of other tasks or episodes) is a ValueError too
        curves, heuristics = budget.gather(budget.parse_points(args.point))
    except ValueError as err:
        parser.error(str(err))
    text = budget.table(curves, heuristics)
    table = args.out.with_suffix(".md")
    print(budget.figure(curves, heuristics, args.out, args.x_label, not args.linear_x))
    table.write_text(text + "\n")
    print(f"{text}\nwrote {table}")


if __name__ == "__main__":
    main()
