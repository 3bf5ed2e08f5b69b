"""Metric logging: ``metrics.csv`` in the run dir (always) plus one dashboard backend.

Metric names are stable across agents (``train/``, ``loss/``, ``eval/``, ``time/``) and are
logged against collected frames. ``logger=wandb`` runs wandb offline with every file under the
run dir; ``logger=csv`` uses TorchRL's CSVLogger (in ``<run dir>/csv/<run name>/``);
``logger=tensorboard`` TorchRL's TensorboardLogger (event files in
``<run dir>/tensorboard/<run name>/``); ``logger=none`` keeps only ``metrics.csv``.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Any

from torchrl.record.loggers import CSVLogger, Logger, TensorboardLogger, WandbLogger

BACKENDS = ("wandb", "csv", "tensorboard", "none")


def make_backend(
    backend: str,
    run_dir: Path,
    exp_name: str,
    config: dict[str, Any],
    project: str = "uav_torchrl",
    mode: str = "offline",
    run_id: str | None = None,
    group: str | None = None,
) -> Logger | None:
    """The dashboard logger of ``logger.backend``.

    Args:
        backend: ``wandb``, ``csv``, ``tensorboard`` or ``none``.
        run_dir: the run's output folder; wandb's files, cache and config stay below it.
        exp_name: the run's name on the dashboard.
        config: the resolved run config, recorded by wandb.
        project, group: wandb project and group.
        mode: wandb mode, ``offline`` (default: no account or network needed) or ``online``.
        run_id: wandb run id, kept in checkpoints so a resumed run continues the same run.
    """
    if backend not in BACKENDS:
        raise ValueError(f"logger.backend={backend!r} is not one of {list(BACKENDS)}")
    if backend == "none":
        return None
    if backend == "csv":
        return CSVLogger(exp_name=exp_name, log_dir=str(run_dir / "csv"))
    if backend == "tensorboard":  # <run dir>/tensorboard/<exp_name>/events.out.tfevents.*
        return TensorboardLogger(exp_name=exp_name, log_dir=str(run_dir / "tensorboard"))
    if mode not in ("offline", "online"):
        raise ValueError(f"logger.mode={mode!r} is not one of ['offline', 'online']")
    # wandb.init(dir=D) writes its runs to D/wandb: with D the run dir they land in
    # <run dir>/wandb/offline-run-*, and the cache, config and artifacts stay beside them
    wandb_dir = run_dir / "wandb"
    dirs = (("WANDB_CACHE_DIR", "cache"), ("WANDB_CONFIG_DIR", "config"),
            ("WANDB_DATA_DIR", "data"), ("WANDB_ARTIFACT_DIR", "artifacts"))  # fmt: skip
    for var, sub in dirs:
        path = wandb_dir / sub
        path.mkdir(parents=True, exist_ok=True)
        os.environ[var] = str(path)
    os.environ["WANDB_DIR"] = str(run_dir)
    os.environ["WANDB_SILENT"] = "true"
    return WandbLogger(exp_name=exp_name, offline=mode == "offline", save_dir=str(run_dir),
                       project=project, id=run_id, group=group, config=config,
                       log_env_packages=False)  # fmt: skip


class MetricsLogger:
    """Writes every logged row to ``<run_dir>/metrics.csv`` (``frames``, ``iteration`` and each
    metric) and forwards the scalars to the backend, against frames.

    Args:
        run_dir: output folder.
        backend: a TorchRL logger or None.
        rows: rows already logged by an earlier part of this run (when resuming).
    """

    def __init__(self, run_dir: Path, backend: Logger | None, rows: list[dict] | None = None):
        self.path = run_dir / "metrics.csv"
        self.backend = backend
        self.rows: list[dict[str, Any]] = list(rows or [])
        self._columns: dict[str, None] = {}
        for row in self.rows:
            self._columns.update(dict.fromkeys(row))
        self._stale = True  # the file may hold rows past ``rows`` (a resumed run): rewrite it

    def log(self, frames: int, iteration: int, metrics: dict[str, float]) -> None:
        row = {"frames": frames, "iteration": iteration, **metrics}
        self.rows.append(row)
        if self._stale or not self._columns.keys() >= row.keys():
            self._columns.update(dict.fromkeys(row))
            self._rewrite()  # a new column (e.g. the first evaluation): a new header
        else:  # appending keeps a row O(1): rewriting every row each time was O(n^2)
            with self.path.open("a", newline="") as f:
                csv.DictWriter(f, fieldnames=list(self._columns)).writerow(row)
        if self.backend is not None:
            self.backend.log_metrics({k: float(v) for k, v in metrics.items()}, step=frames)

    def _rewrite(self) -> None:
        tmp = self.path.with_suffix(".csv.tmp")
        with tmp.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(self._columns))
            writer.writeheader()
            writer.writerows(self.rows)
        os.replace(tmp, self.path)
        self._stale = False

    def close(self) -> None:
        experiment = getattr(self.backend, "experiment", None)
        if isinstance(self.backend, WandbLogger) and experiment is not None:
            experiment.finish()
        elif isinstance(self.backend, TensorboardLogger) and experiment is not None:
            experiment.close()  # flushes the event file


def write_whole(path: Path, text: str) -> None:
    """Writes ``text`` to ``path`` whole or not at all (through ``<path>.tmp``): a reader, or a
    run launched again, never sees a half-written file."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def read_rows(path: Path, up_to_iteration: int) -> list[dict[str, Any]]:
    """The rows of an existing ``metrics.csv`` up to ``up_to_iteration`` (numbers as floats,
    ``frames`` and ``iteration`` as ints, empty cells dropped)."""
    if not path.exists():
        return []
    with path.open(newline="") as f:
        rows = []
        for raw in csv.DictReader(f):
            if None in raw.values():  # a row cut short (the run was killed while writing it)
                continue
            row: dict[str, Any] = {k: float(v) for k, v in raw.items() if v != ""}
            row["frames"], row["iteration"] = int(row["frames"]), int(row["iteration"])
            if row["iteration"] <= up_to_iteration:
                rows.append(row)
    return rows
