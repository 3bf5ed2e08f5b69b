"""Gather train runs into one tidy CSV, figures and a markdown table:
``python -m uav_torchrl.report DIR [DIR ...] [--out REPORT_DIR] [--metric eval/cost] [--x KEY]``.

Each ``DIR`` is a run dir or a multirun dir whose job folders are run dirs (a ``metrics.csv``
each). A run's label is its agent and update rule and the overrides in which the reported runs
differ, without the seed and the keys that do not change what is learned (logging, progress,
device): ``cadrl (trpo), agent.loss.max_kl=0.02`` (:func:`uav_torchrl.training.run_names.labels`);
runs with the same label are its seeds. Writes, under ``--out`` (default: the first ``DIR``'s
``report/``):

- ``runs.csv``: one row per run, iteration and metric (``label, seed, run, frames, iteration,
  metric, value``), and per run its final evaluation (``eval.json``, metric ``final/<name>``)
  and the heuristics played on the same episodes (``baselines.json``, ``baseline/<policy>/<name>``);
- ``<metric>.png`` / ``.pdf``: the metric against frames, mean and 95% interval over seeds per
  label, the heuristics dashed;
- ``report.md``: per label the final cost, AoI, energy and restoring share (mean ± 95% interval
  over seeds, Student's t, and n) and the heuristics' cost on the same episodes.

With ``--x KEY`` (a swept override, e.g. ``env.n_sensors`` for Fig. 4) the figure is instead
``sweep_<KEY>.png`` / ``.pdf``: the final cost, AoI, energy and training time against the key's
values, one line per label (without the key; mean and 95% interval over seeds), the heuristics
played on the same episodes dashed; ``report.md`` gets the same numbers as a table.

A task-change study (``experiment=fig7_task_change``) gets ``task_change.json``,
``task_change.md`` (the cost after the switch per method, with the heuristics) and
``fig7_task_change.png`` instead.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from uav_torchrl.experiments import task_change
from uav_torchrl.plots import curves, plt, save_figure
from uav_torchrl.training.evaluation import mean_ci
from uav_torchrl.training.logging import read_rows
from uav_torchrl.training.run_names import key_of, labels, overrides_of, run_dirs

FINAL = ("cost", "avg_aoi", "avg_energy", "restoring_frac")
SWEPT = ("cost", "avg_aoi", "avg_energy", "seconds")  # the panels of a sweep figure
UNITS = {"avg_aoi": "avg AoI (slots)", "avg_energy": "avg energy (J/slot)",
         "seconds": "training time (s)"}  # fmt: skip


def gather(dirs: list[Path]) -> dict[str, list[Path]]:
    """``{label: [run dirs]}`` over every run of ``dirs`` (in label order of first sight)."""
    runs = [run for d in dirs for run in run_dirs(d)]
    named = labels(runs)
    groups: dict[str, list[Path]] = {}
    for run in runs:
        groups.setdefault(named[run], []).append(run)
    return groups


def tidy_rows(groups: dict[str, list[Path]]) -> list[dict]:
    """The rows of ``runs.csv``."""
    out = []
    for label, runs in groups.items():
        for run in runs:
            seed = overrides_of(run)[1]
            base = {"label": label, "seed": seed, "run": str(run)}
            for row in read_rows(run / "metrics.csv", 10**12):
                for metric, value in row.items():
                    if metric not in ("frames", "iteration"):
                        out.append({**base, "frames": row["frames"], "iteration": row["iteration"],
                                    "metric": metric, "value": value})  # fmt: skip
            for name, metrics in _finals(run).items():
                prefix = "final" if name == "final" else f"baseline/{name}"
                for metric, stats in metrics.items():
                    row = {"frames": "", "iteration": "", "metric": f"{prefix}/{metric}"}
                    out.append({**base, **row, "value": stats["mean"]})
    return out


def _finals(run: Path) -> dict[str, dict]:
    """``{"final": eval.json metrics, <heuristic>: baselines.json metrics}`` that exist."""
    out = {}
    if (run / "eval.json").is_file():
        out["final"] = json.loads((run / "eval.json").read_text())["metrics"]
    if (run / "baselines.json").is_file():
        out.update(json.loads((run / "baselines.json").read_text()))
    return out


def table(groups: dict[str, list[Path]]) -> str:
    """``report.md``: per label its final metrics, then each heuristic's cost on that label's
    evaluation episodes (a sweep over the env changes them)."""
    finals = {label: [_finals(r) for r in runs] for label, runs in groups.items()}
    heuristics = list(dict.fromkeys(h for fs in finals.values() for f in fs for h in f
                                    if h != "final"))  # fmt: skip
    reported = {m for fs in finals.values() for f in fs for m in f.get("final", {})}
    metrics = list(FINAL) if reported & set(FINAL) else ["return"]  # a gymnasium task: its return
    head = "| label | n | " + " | ".join([*metrics, *(f"{h} cost" for h in heuristics)]) + " |"
    lines = [head, "|---|---:|" + "---:|" * (len(metrics) + len(heuristics))]
    for label, fs in finals.items():
        done = [f["final"] for f in fs if "final" in f]
        if not done:
            continue
        cells = [_cell([d[m]["mean"] for d in done if m in d]) for m in metrics]
        cells += [_cell([f[h]["cost"]["mean"] for f in fs if h in f]) for h in heuristics]
        lines.append(f"| {label} | {len(done)} | " + " | ".join(cells) + " |")
    lines.append("\nmean ± 95% interval over the seeds (Student's t) of each run's final "
                 "deterministic evaluation; the heuristics on the same episodes")  # fmt: skip
    return "\n".join(lines)


def _cell(values: list[float]) -> str:
    if not values:
        return ""
    mean, half = mean_ci(values)
    digits = 1 if abs(mean) >= 10 else 3  # shares and small quantities keep their digits
    return f"{mean:.{digits}f} ± {half:.{digits}f}" if len(values) > 1 else f"{mean:.{digits}f}"


def sweep(dirs: list[Path], key: str) -> dict[str, dict[float | str, list[dict]]]:
    """``{label without key: {value of key: [per seed: {"final": ..., <heuristic>: ...,
    "seconds": ...}]}}`` over the finished runs of ``dirs`` (those with an ``eval.json``);
    numeric values are floats, others (``agent/loss=ppo``) stay strings."""
    swept = {}
    for run in (run for d in dirs for run in run_dirs(d)):
        values = [o.partition("=")[2] for o in overrides_of(run)[0] if key_of(o) == key]
        if values and "final" in _finals(run):
            swept[run] = values[0]
    if not swept:
        raise ValueError(f"no finished run of {[str(d) for d in dirs]} sets {key}=...")
    named = labels(list(swept), without=key)
    out: dict[str, dict[float | str, list[dict]]] = {}
    for run, shown in swept.items():
        finals = _finals(run)
        rows = read_rows(run / "metrics.csv", 10**12)
        # collection and updates over every row: a resumed run's time/elapsed restarts
        finals["seconds"] = sum(r.get("time/collect", 0.0) + r.get("time/update", 0.0)
                                for r in rows)  # fmt: skip
        try:
            value: float | str = float(shown)
        except ValueError:
            value = shown
        out.setdefault(named[run], {}).setdefault(value, []).append(finals)
    return out


def _in_order(xs: dict) -> list:
    """A sweep's ``(value, runs)`` pairs, numbers first in order, then strings."""
    return sorted(xs.items(), key=lambda kv: (isinstance(kv[0], str), kv[0]))


def _heuristics(points: dict[str, dict]) -> list[str]:
    """The heuristics played beside the runs of a sweep, in order of first sight."""
    seen = (h for xs in points.values() for fs in xs.values() for f in fs for h in f)
    return list(dict.fromkeys(h for h in seen if h not in ("final", "seconds")))


def _values(finals: list[dict], source: str, metric: str) -> list[float]:
    """``metric`` of ``source`` (``final`` or a heuristic) over the seeds that have it; the
    training time only for the runs themselves."""
    if metric == "seconds":
        return [f["seconds"] for f in finals] if source == "final" else []
    return [f[source][metric]["mean"] for f in finals if metric in f.get(source, {})]


def sweep_figure(points: dict[str, dict], key: str, out: Path) -> Path:
    """One panel per :data:`SWEPT` metric against ``key``: every label's mean and 95% interval
    over seeds, and the heuristics (on the same episodes, averaged over every label's runs at
    that value) dashed; PNG and PDF."""
    merged: dict[float | str, list[dict]] = {}
    for xs in points.values():
        for x, fs in xs.items():
            merged.setdefault(x, []).extend(fs)
    fig, axes = plt.subplots(1, len(SWEPT), figsize=(4.2 * len(SWEPT), 3.8))
    for ax, metric in zip(axes, SWEPT, strict=True):
        for i, (label, xs) in enumerate(points.items()):
            line = [(x, *mean_ci(v)) for x, fs in _in_order(xs)
                    if (v := _values(fs, "final", metric))]  # fmt: skip
            if line:
                x, m, h = zip(*line, strict=True)
                ax.errorbar(x, m, yerr=h, color=f"C{i}", marker="o", capsize=3, label=label)
        for j, name in enumerate(_heuristics(points)):
            line = [(x, sum(v) / len(v)) for x, fs in _in_order(merged)
                    if (v := _values(fs, name, metric))]  # fmt: skip
            if line:
                ax.plot(*zip(*line, strict=True), ls="--", marker=".",
                        color=f"C{len(points) + j}", label=name)  # fmt: skip
        ax.set_xlabel(key)
        ax.set_ylabel(UNITS.get(metric, metric))
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    return save_figure(fig, axes[-1], out, pdf=True)


def sweep_table(points: dict[str, dict], key: str) -> str:
    """The sweep's numbers: per label and value the final metrics, then the heuristics' cost."""
    heuristics = _heuristics(points)
    columns = [*SWEPT, *(f"{h} cost" for h in heuristics)]
    lines = [f"| label | {key} | n | " + " | ".join(columns) + " |",
             "|---|---:|---:|" + "---:|" * len(columns)]  # fmt: skip
    for label, xs in points.items():
        for x, fs in _in_order(xs):
            cells = [_cell(_values(fs, "final", m)) for m in SWEPT]
            cells += [_cell(_values(fs, h, "cost")) for h in heuristics]
            shown = f"{x:g}" if isinstance(x, float) else x
            lines.append(f"| {label} | {shown} | {len(fs)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write(dirs: list[Path], out: Path, metric: str = "eval/cost",
          x: str | None = None) -> dict[str, Path]:  # fmt: skip
    """Writes ``runs.csv``, the figure (the learning curves, or with ``x`` the sweep figure)
    and ``report.md`` under ``out``; returns their paths. A task-change study (Fig. 7: its jobs
    hold a ``task_change.json``) gets its own table and figure
    (:func:`uav_torchrl.experiments.task_change.write_report`)."""
    if any(task_change.jobs(d) for d in dirs):
        return task_change.write_report(dirs, out)
    groups = gather(dirs)
    out.mkdir(parents=True, exist_ok=True)
    rows = tidy_rows(groups)
    with (out / "runs.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=["label", "seed", "run", "frames", "iteration",
                                               "metric", "value"])  # fmt: skip
        writer.writeheader()
        writer.writerows(rows)
    md = out / "report.md"
    text = table(groups)
    if x is None:
        fig = curves(groups, out / f"{metric.replace('/', '_')}.png", metric, pdf=True)
    else:
        points = sweep(dirs, x)
        fig = sweep_figure(points, x, out / f"sweep_{x.replace('/', '_')}.png")
        text += f"\n\n## Against {x}\n\n" + sweep_table(points, x)
    md.write_text(text + "\n")
    return {"csv": out / "runs.csv", "table": md, "figure": fig}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m uav_torchrl.report", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )  # fmt: skip
    parser.add_argument("dirs", nargs="+", type=Path, help="run dirs or multirun dirs")
    parser.add_argument("--out", type=Path, help="where to write (default: DIR/report)")
    parser.add_argument("--metric", default="eval/cost", help="the figure's metric")
    parser.add_argument("--x", metavar="KEY", help="a swept override (e.g. env.n_sensors): "
                        "the final metrics against its values")  # fmt: skip
    args = parser.parse_args(argv)
    try:
        paths = write(args.dirs, args.out or args.dirs[0] / "report", args.metric, args.x)
    except ValueError as err:
        parser.error(str(err))
    print(paths["table"].read_text())
    print("\n".join(f"wrote {p}" for p in paths.values()))


if __name__ == "__main__":
    main()
