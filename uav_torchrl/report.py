"""Gather train runs into one tidy CSV, figures and a markdown table:
``python -m uav_torchrl.report DIR [DIR ...] [--out REPORT_DIR] [--metric eval/cost]``.

Each ``DIR`` is a run dir or a multirun dir whose job folders are run dirs (a ``metrics.csv``
each). A run's label is its command-line overrides (``.hydra/overrides.yaml``) without the seed
and the keys that do not change what is learned (logging, progress, device); runs with the same
label are its seeds. Writes, under ``--out`` (default: the first ``DIR``'s ``report/``):

- ``runs.csv``: one row per run, iteration and metric (``label, seed, run, frames, iteration,
  metric, value``), and per run its final evaluation (``eval.json``, metric ``final/<name>``)
  and the heuristics played on the same episodes (``baselines.json``, ``baseline/<policy>/<name>``);
- ``<metric>.png`` / ``.pdf``: the metric against frames, mean and 95% interval over seeds per
  label, the heuristics dashed;
- ``report.md``: per label the final cost, AoI, energy and restoring share (mean ± 95% interval
  over seeds, Student's t, and n) and the heuristics' cost on the same episodes.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from omegaconf import OmegaConf

from uav_torchrl.plots import curves, run_dirs
from uav_torchrl.training.evaluation import mean_ci
from uav_torchrl.training.logging import read_rows

# Overrides that do not change what a run learns: left out of its label.
IGNORED = ("seed", "logger", "trainer.progress", "device", "compare_baselines")
FINAL = ("cost", "avg_aoi", "avg_energy", "restoring_frac")


def label_of(run: Path) -> tuple[str, int]:
    """``(label, seed)`` of a run dir from its ``.hydra/overrides.yaml`` (none: its folder
    name, seed from its config or 0)."""
    path = run / ".hydra" / "overrides.yaml"
    overrides = OmegaConf.to_container(OmegaConf.load(path)) if path.is_file() else []
    kept, seed = [], None
    for item in overrides:
        key, _, value = item.lstrip("+~").partition("=")
        if key == "seed":
            seed = int(value)
        elif key not in IGNORED and not key.startswith("hydra."):
            kept.append(item)
    if seed is None:
        config = run / ".hydra" / "config.yaml"
        seed = int(OmegaConf.load(config).get("seed", 0)) if config.is_file() else 0
    return (",".join(kept) if kept else (run.name if not path.is_file() else "defaults")), seed


def gather(dirs: list[Path]) -> dict[str, list[Path]]:
    """``{label: [run dirs]}`` over every run of ``dirs`` (in label order of first sight)."""
    groups: dict[str, list[Path]] = {}
    for d in dirs:
        for run in run_dirs(d):
            groups.setdefault(label_of(run)[0], []).append(run)
    return groups


def tidy_rows(groups: dict[str, list[Path]]) -> list[dict]:
    """The rows of ``runs.csv``."""
    out = []
    for label, runs in groups.items():
        for run in runs:
            seed = label_of(run)[1]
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
    head = "| label | n | " + " | ".join([*FINAL, *(f"{h} cost" for h in heuristics)]) + " |"
    lines = [head, "|---|---:|" + "---:|" * (len(FINAL) + len(heuristics))]
    for label, fs in finals.items():
        done = [f["final"] for f in fs if "final" in f]
        if not done:
            continue
        cells = [_cell([d[m]["mean"] for d in done if m in d]) for m in FINAL]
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


def write(dirs: list[Path], out: Path, metric: str = "eval/cost") -> dict[str, Path]:
    """Writes ``runs.csv``, the figure and ``report.md`` under ``out``; returns their paths."""
    groups = gather(dirs)
    out.mkdir(parents=True, exist_ok=True)
    rows = tidy_rows(groups)
    with (out / "runs.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=["label", "seed", "run", "frames", "iteration",
                                               "metric", "value"])  # fmt: skip
        writer.writeheader()
        writer.writerows(rows)
    md = out / "report.md"
    md.write_text(table(groups) + "\n")
    fig = curves(groups, out / f"{metric.replace('/', '_')}.png", metric, pdf=True)
    return {"csv": out / "runs.csv", "table": md, "figure": fig}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m uav_torchrl.report", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )  # fmt: skip
    parser.add_argument("dirs", nargs="+", type=Path, help="run dirs or multirun dirs")
    parser.add_argument("--out", type=Path, help="where to write (default: DIR/report)")
    parser.add_argument("--metric", default="eval/cost", help="the figure's metric")
    args = parser.parse_args(argv)
    try:
        paths = write(args.dirs, args.out or args.dirs[0] / "report", args.metric)
    except ValueError as err:
        parser.error(str(err))
    print(paths["table"].read_text())
    print("\n".join(f"wrote {p}" for p in paths.values()))


if __name__ == "__main__":
    main()
