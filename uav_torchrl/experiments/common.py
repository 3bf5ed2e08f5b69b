"""What the experiment studies share: composing the train config, training a run (or reusing
one that finished, so an interrupted study continues where it stopped), reading a run's
curve (and, re-exported, the mean and 95% interval over seeds)."""

from __future__ import annotations

import json
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.errors import HydraException
from hydra.initialize import get_gh_backup, restore_gh_from_backup
from omegaconf import DictConfig

from uav_torchrl.cli import CONF_DIR, hydra_error
from uav_torchrl.training.evaluation import mean_ci
from uav_torchrl.training.experiment import Experiment
from uav_torchrl.training.logging import read_rows


def train_config(overrides: Sequence[str]) -> DictConfig:
    """The train entry point's config with ``overrides`` (as on the command line); also inside
    a running Hydra job (a study's job composes its runs' configs), whose Hydra state is put
    back afterwards."""
    backup = get_gh_backup()
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            return compose("config", overrides=list(overrides))
    except HydraException as err:  # a bad override of the study's (task_change.overrides)
        raise ValueError(f"a run of the study: {hydra_error(err) or err}") from err
    finally:
        restore_gh_from_backup(backup)


def quoted(path: Path | str) -> str:
    """``path`` as a quoted override value: a study's job folders have ``=`` and ``,`` in
    their names (``1_seed=0,task_change.method=cadrl``), which Hydra's parser would split."""
    return '"' + str(path).replace("\\", "\\\\").replace('"', '\\"') + '"'


def train(overrides: Sequence[str], run_dir: Path, name: str) -> Path:
    """Trains the run of ``overrides`` in ``run_dir``; a run dir that holds its ``eval.json``
    is reused, one with a checkpoint but no ``eval.json`` (killed) is resumed. A run dir made
    with other overrides (another budget, say) is an error, not silently reused. A stop signal
    (SIGINT, SIGTERM) ends the run with its checkpoint and exits with 128 + its number."""
    overrides = list(overrides)
    record = run_dir / "overrides.json"
    if record.exists() and json.loads(record.read_text()) != overrides:
        previous = set(json.loads(record.read_text()))
        raise ValueError(
            f"{run_dir} was made with other overrides: only there "
            f"{sorted(previous - set(overrides))}, only now {sorted(set(overrides) - previous)}; "
            "pick another --out or delete it"
        )
    if (run_dir / "eval.json").exists():
        return run_dir
    run_dir.mkdir(parents=True, exist_ok=True)
    record.write_text(json.dumps(overrides))
    if (run_dir / "checkpoints" / "last.pt").exists():
        overrides.append(f"resume={quoted(run_dir)}")
    experiment = Experiment(train_config(overrides), run_dir, name=name)
    if experiment.run() is None:  # a stop signal: the run checkpointed; stop the whole study
        signum = experiment.stopped_by
        print(f"{signal.Signals(signum).name} stopped {run_dir} (checkpointed); the same "
              "command continues the study", file=sys.stderr)  # fmt: skip
        raise SystemExit(128 + signum)
    return run_dir


def meta_frames(meta_iterations: int, overrides: Sequence[str] = ()) -> int:
    """The frames of ``meta_iterations`` meta-iterations of the ``agent=mlcadrl`` config."""
    cfg = train_config(["agent=mlcadrl", *overrides])
    return meta_iterations * cfg.trainer.frames_per_batch * (cfg.agent.inner_steps + 1)


def curve(run_dir: Path, metric: str = "eval/cost") -> list[tuple[float, float]]:
    """``(episodes, value)`` of each logged row with ``metric`` (episodes = frames / T)."""
    horizon = json.loads((run_dir / "eval.json").read_text())["env"].get("horizon", 100)
    return [(r["frames"] / horizon, r[metric]) for r in read_rows(run_dir / "metrics.csv", 10**12)
            if metric in r]  # fmt: skip


__all__ = ["curve", "mean_ci", "meta_frames", "quoted", "train", "train_config"]
