"""Train an agent: ``python -m uav_torchrl.train [agent=cadrl] [trainer=smoke] [env=gym ...]``.

The run dir gets ``.hydra/``, ``train.log``, ``metrics.csv``, ``checkpoints/last.pt``,
``eval.json`` and, on the UAV task, ``baselines.json`` (the AoI heuristic and random on the same
evaluation episodes). ``resume=RUN_DIR`` continues an interrupted run with the config it was
trained with. A run dir that already holds a run is refused unless ``existing=continue``
(resume or keep it) or ``existing=overwrite`` (replace it) says what to do with it. Exit
statuses: :mod:`uav_torchrl.errors` (``--help`` lists them).
"""

from __future__ import annotations

import json
import logging
import signal
import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from uav_torchrl.agents.heuristics import evaluate_baselines
from uav_torchrl.cli import entry_point, one_line_hydra_errors
from uav_torchrl.errors import EXIT_SIGNAL_BASE, RunDirError, check_choice
from uav_torchrl.training.evaluation import format_table, summarize
from uav_torchrl.training.experiment import Experiment
from uav_torchrl.training.resume import (
    EXISTING,
    clear_run,
    existing_action,
    held_frames,
    resumed_choices,
    resumed_config,
    with_resumable_keys,
)
from uav_torchrl.utils import tune_allocator

one_line_hydra_errors()  # Hydra's own errors (an unknown key, ...) as one line, exit 2

log = logging.getLogger("uav_torchrl.train")


@hydra.main(config_path="conf", config_name="config", version_base="1.3")
@entry_point
def main(cfg: DictConfig) -> float:
    """Trains, evaluates and returns the final deterministic cost (on a gymnasium task minus
    the return): the objective of a sweeper (``hydra/sweeper=optuna`` minimises it)."""
    tune_allocator()
    hc = HydraConfig.get()
    if cfg.get("task_change") is not None:  # a job of the task-change study (Fig. 7)
        from uav_torchrl.experiments.task_change import run_job

        return run_job(cfg, Path(hc.runtime.output_dir))["objective"]
    name = hc.runtime.choices["agent"]
    choices = {g: c for g, c in hc.runtime.choices.items() if not g.startswith("hydra/")}
    run_dir = Path(hc.runtime.output_dir)
    check_choice("existing", cfg.existing, EXISTING)
    action = "new" if cfg.resume else existing_action(run_dir, cfg.existing,
                                                      cfg.trainer.total_frames)  # fmt: skip
    if action == "refuse":
        raise RunDirError(
            f"{shown_path(run_dir)} holds a run ({held_frames(run_dir)} frames); pass "
            "existing=continue to resume it or existing=overwrite to replace it"
        )
    if action == "keep":  # a finished job
        log.info("%s finished earlier (existing=continue): kept as it is", run_dir)
        return objective(json.loads((run_dir / "eval.json").read_text())["metrics"])
    clear = None
    if action == "overwrite":  # existing=overwrite, or continue with nothing to resume

        def clear() -> None:  # once the new run is built and checked
            clear_run(run_dir, run_dir / f"{hc.job.name}.log", cfg.logger.get("name"))
            log.info("%s held a run (existing=%s): its files deleted, training anew", run_dir,
                     cfg.existing)  # fmt: skip

    if action == "resume":  # stopped, or finished with a smaller budget
        cfg.resume = str(run_dir)
    if cfg.resume:
        composed = cfg
        cfg, checkpoint = resumed_config(cfg, hc.overrides.task, hc.runtime.choices)
        if action == "resume":  # the study's budget as its files now say, not the checkpoint's
            cfg = with_resumable_keys(cfg, composed)
        name = checkpoint.get("name", name)
        choices = resumed_choices(checkpoint, choices)
        log.info("resuming %s at iteration %d (%d frames)", cfg.resume, checkpoint["iteration"],
                 checkpoint["frames"])  # fmt: skip
    experiment = Experiment(cfg, run_dir, name=name, choices=choices, before_writing=clear)
    report = experiment.run()
    if report is None:
        stopped(experiment)
    rows = {name: report["metrics"]}
    env = experiment.eval_env
    if cfg.compare_baselines and hasattr(env, "tasks"):
        played = evaluate_baselines(
            env, cfg.seed + 1, cfg.trainer.eval_episodes, planner=cfg.get("compare_planner", False)
        )  # its episodes
        baselines = {label: summarize(metrics) for label, metrics in played.items()}
        (experiment.run_dir / "baselines.json").write_text(json.dumps(baselines, indent=2))
        rows.update(baselines)
    log.info("results:\n%s", format_table(rows))
    log.info("run dir: %s", experiment.run_dir)
    return objective(report["metrics"])


def shown_path(path: Path) -> str:
    """``path`` as a user would type it: relative to the working dir when it lies inside."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def objective(metrics: dict) -> float:
    """The value a sweeper minimises: the evaluated cost (a gymnasium task: minus its return)."""
    return metrics["cost"]["mean"] if "cost" in metrics else -metrics["return"]["mean"]


def stopped(experiment: Experiment) -> None:
    """Says where a signal stopped the run and how to resume it, and exits with 128 + the
    signal's number (130 for SIGINT, 143 for SIGTERM)."""
    signum = experiment.stopped_by or signal.SIGINT
    total = experiment.cfg.trainer.total_frames
    log.warning(
        "stopped by %s at iteration %d (%d of %d frames); checkpoint %s; continue with: "
        "python -m uav_torchrl.train resume=%s", signal.Signals(signum).name,
        experiment.iteration, experiment.frames, total, experiment.ckpt_path, experiment.run_dir,
    )  # fmt: skip
    sys.exit(EXIT_SIGNAL_BASE + signum)


if __name__ == "__main__":
    main()
