"""A train run's dir: what it holds, and what the train entry point does with one that already
holds a run (``existing=``) or that it resumes (``resume=``): :func:`start`.

A run dir holds a run when it holds any of :data:`RUN_FILES`. A train job in such a dir is
refused with one line naming the two other choices (``existing=refuse``, the default), kept as
it is when it is finished (``existing=continue``, the studies'), resumed from its checkpoint
(``continue``) or trained anew once the new run is built and checked, its earlier files deleted
(``existing=overwrite``, or ``continue`` with nothing to resume). A refused, kept or resumed
dir keeps its ``.hydra/`` (the ``uav_output_subdir`` resolver of :mod:`uav_torchrl.cli`).
"""

from __future__ import annotations

import json
import logging
import shutil
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from uav_torchrl.errors import RunDirError, check_choice
from uav_torchrl.training.checkpoint import CheckpointError, load_checkpoint
from uav_torchrl.training.logging import read_rows
from uav_torchrl.training.resume import (
    checkpoint_path,
    resumed_choices,
    resumed_config,
    with_resumable_keys,
)

log = logging.getLogger(__name__)

# existing=: refuse (the default: a one-line error) | continue (keep a finished run, resume a
# checkpointed one; the studies') | overwrite (delete the earlier run's files, train anew)
EXISTING = ("refuse", "continue", "overwrite")
# A run dir holding any of these holds a run.
RUN_FILES = ("checkpoints/last.pt", "metrics.csv", "eval.json")
# What a train run writes (``existing=overwrite`` deletes them; its log file is emptied).
RUN_OUTPUTS = ("checkpoints/last.pt", "metrics.csv", "eval.json", "baselines.json")


@dataclass
class Start:
    """How a train job starts (:func:`start`): the config to train (the composed one, or a
    resumed run's own), the agent's name, the config group choices its checkpoint keeps, what to
    call before the run writes (``existing=overwrite`` deletes the earlier run then) and, for a
    finished run kept as it is, its ``eval.json`` (nothing is trained)."""

    cfg: DictConfig
    name: str
    choices: dict[str, Any] | None
    before_writing: Callable[[], None] | None = None
    finished: dict[str, Any] | None = None


def start(cfg: DictConfig, run_dir: Path, overrides: Iterable[str], choices: Mapping[str, Any],
          log_file: Path) -> Start:  # fmt: skip
    """What a train job does in ``run_dir`` (its Hydra run dir), from ``existing=`` and
    ``resume=`` (module docstring); ``overrides`` and ``choices`` are the command line's
    (Hydra's ``overrides.task`` and ``runtime.choices``), ``log_file`` the entry point's log.

    Raises:
        RunDirError: ``run_dir`` holds a run that ``existing=refuse`` keeps.
        CheckpointError: a resume whose checkpoint is missing, or whose overrides change keys
            that must stay (:func:`~uav_torchrl.training.resume.resumed_config`).
    """
    check_choice("existing", cfg.existing, EXISTING)
    name = choices["agent"]
    chosen = {g: c for g, c in choices.items() if not g.startswith("hydra/")}
    total = cfg.trainer.total_frames
    action = "new" if cfg.resume else existing_action(run_dir, cfg.existing, total)
    if action == "refuse":
        raise RunDirError(
            f"{shown_path(run_dir)} holds a run ({held_frames(run_dir)} frames); pass "
            "existing=continue to resume it or existing=overwrite to replace it"
        )
    if action == "keep":  # a finished job
        log.info("%s finished earlier (existing=continue): kept as it is", run_dir)
        return Start(cfg, name, chosen, finished=json.loads((run_dir / "eval.json").read_text()))
    if action == "overwrite":  # existing=overwrite, or continue with nothing to resume

        def clear() -> None:  # once the new run is built and checked
            clear_run(run_dir, log_file, cfg.logger.get("name"))
            log.info("%s held a run (existing=%s): its files deleted, training anew", run_dir,
                     cfg.existing)  # fmt: skip

        return Start(cfg, name, chosen, before_writing=clear)
    if action == "resume":  # stopped, or finished with a smaller budget
        cfg.resume = str(run_dir)
    if not cfg.resume:
        return Start(cfg, name, chosen)
    composed = cfg
    cfg, checkpoint = resumed_config(cfg, overrides, choices)
    if action == "resume":  # the study's budget as its files now say, not the checkpoint's
        cfg = with_resumable_keys(cfg, composed)
    log.info("resuming %s at iteration %d (%d frames)", cfg.resume, checkpoint["iteration"],
             checkpoint["frames"])  # fmt: skip
    return Start(cfg, checkpoint.get("name", name), resumed_choices(checkpoint, chosen))


def shown_path(path: Path) -> str:
    """``path`` as a user would type it: relative to the working dir when it lies inside."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def holds_run(run_dir: Path) -> bool:
    """Whether ``run_dir`` holds a run (any of :data:`RUN_FILES`)."""
    return any((run_dir / name).is_file() for name in RUN_FILES)


def eval_frames(run_dir: Path) -> int | None:
    """The frames of the train run's ``eval.json`` in ``run_dir``; None when there is none, or
    it is not a train run's (an ``evaluate`` report has no frames) or not whole."""
    try:
        return int(json.loads((run_dir / "eval.json").read_text())["frames"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def held_frames(run_dir: Path) -> int:
    """The frames of the run ``run_dir`` holds: its ``eval.json``'s, else its ``metrics.csv``'s
    last row's, else its checkpoint's."""
    if (frames := eval_frames(run_dir)) is not None:
        return frames
    if (run_dir / "metrics.csv").is_file() and (rows := read_rows(run_dir / "metrics.csv", 10**18)):
        return int(rows[-1]["frames"])
    ckpt = checkpoint_path(run_dir)
    try:
        return int(load_checkpoint(ckpt)["frames"]) if ckpt.is_file() else 0
    except CheckpointError:  # a corrupt checkpoint still holds a run: the refusal names it
        return 0


def existing_action(run_dir: Path, existing: Any, total_frames: Any) -> str:
    """What a train run does in ``run_dir`` (not a ``resume=``): ``"new"`` (it holds no run),
    ``"refuse"`` (``existing=refuse``, or a value that is not one of :data:`EXISTING`),
    ``"keep"`` (``existing=continue`` and its ``eval.json`` is of ``total_frames`` or more),
    ``"resume"`` (``existing=continue`` and a checkpoint) or ``"overwrite"`` (``existing=
    overwrite``, or ``continue`` with nothing to resume: train anew)."""
    if not holds_run(run_dir):
        return "new"
    if existing == "overwrite":
        return "overwrite"
    if existing != "continue":
        return "refuse"
    done = eval_frames(run_dir)
    if done is not None and done >= total_frames:
        return "keep"
    return "resume" if checkpoint_path(run_dir).is_file() else "overwrite"


def clear_run(run_dir: Path, log_file: Path, exp_name: str | None = None) -> None:
    """Deletes what an earlier run wrote into ``run_dir`` and empties ``log_file`` (the entry
    point's log, which Hydra has opened to append): its checkpoints (``last.pt`` and the kept
    ones), ``metrics.csv``, ``eval.json``, ``baselines.json``, wandb's offline runs and the CSV
    and TensorBoard loggers' folders of its name (``exp_name``, else the run dir's name). Other
    files stay, in those folders too, and a folder is removed only when that leaves it empty."""
    name = exp_name or run_dir.name
    owned = [run_dir / n for n in RUN_OUTPUTS]
    owned += [
        run_dir / "checkpoints" / "last.pt.tmp",
        run_dir / "metrics.csv.tmp",
        run_dir / "eval.json.tmp",
        run_dir / "csv" / name,
        run_dir / "tensorboard" / name,
    ]
    owned += sorted((run_dir / "checkpoints").glob("iteration_*.pt"))  # keep_checkpoints
    owned += sorted((run_dir / "wandb").glob("offline-run-*"))
    owned += [run_dir / "wandb" / n for n in ("latest-run", "debug.log", "debug-internal.log")]
    for path in owned:
        if path.is_symlink() or path.is_file():
            path.unlink()
        elif path.is_dir():
            shutil.rmtree(path)
    for folder in ("checkpoints", "wandb", "csv", "tensorboard"):
        if (run_dir / folder).is_dir() and not any((run_dir / folder).iterdir()):
            (run_dir / folder).rmdir()
    if log_file.is_file():
        log_file.write_bytes(b"")
