"""Train an agent: ``python -m uav_torchrl.train [agent=cadrl] [trainer=smoke] [env=gym ...]``.

The run dir gets ``.hydra/``, ``train.log``, ``metrics.csv``, ``checkpoints/last.pt``,
``eval.json`` and, on the UAV task, ``baselines.json`` (the AoI heuristics, random and the
planner on the same evaluation episodes). ``resume=RUN_DIR`` continues an interrupted run with
the config it was trained with; a run dir that already holds a run is refused unless
``existing=continue`` or ``existing=overwrite`` says what to do with it
(:mod:`uav_torchrl.training.run_dir`). A job runs ``cfg.job`` when a study names its own
(``experiment=fig7_task_change``: a chain of runs, not one), else :func:`train`. Exit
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
from hydra.utils import get_method
from omegaconf import DictConfig

from uav_torchrl.cli import entry_point, one_line_hydra_errors
from uav_torchrl.errors import EXIT_SIGNAL_BASE
from uav_torchrl.evaluate import references
from uav_torchrl.training.evaluation import format_table
from uav_torchrl.training.experiment import Experiment
from uav_torchrl.training.run_dir import start
from uav_torchrl.training.run_names import agent_label
from uav_torchrl.utils import tune_allocator

one_line_hydra_errors()  # Hydra's own errors (an unknown key, ...) as one line, exit 2

log = logging.getLogger("uav_torchrl.train")


@hydra.main(config_path="conf", config_name="config", version_base="1.3")
@entry_point
def main(cfg: DictConfig) -> float:
    """Runs the job and returns its objective, the final deterministic cost (on a gymnasium
    task minus the return): what a sweeper minimises (``hydra/sweeper=optuna``)."""
    tune_allocator()
    job = get_method(cfg.job) if cfg.get("job") else train
    return job(cfg)


def train(cfg: DictConfig) -> float:
    """One training run in the Hydra job's dir: how it starts there (new, resumed, kept or
    refused) → the experiment → the simple policies on its evaluation episodes → the table."""
    hc = HydraConfig.get()
    run_dir = Path(hc.runtime.output_dir)
    plan = start(cfg, run_dir, hc.overrides.task, hc.runtime.choices,
                 run_dir / f"{hc.job.name}.log")  # fmt: skip
    if plan.finished is not None:
        return objective(plan.finished["metrics"])
    experiment = Experiment(plan.cfg, run_dir, name=plan.name, choices=plan.choices,
                            before_writing=plan.before_writing)  # fmt: skip
    report = experiment.run()
    if report is None:
        stopped(experiment)
    rows = {agent_label(plan.choices, plan.name): report["metrics"], **compare(experiment)}
    log.info("results:\n%s", format_table(rows))
    log.info("run dir: %s", experiment.run_dir)
    return objective(report["metrics"])


def compare(experiment: Experiment) -> dict[str, dict]:
    """The simple policies on the run's evaluation episodes (``compare_baselines``, on the UAV
    task; the planner with ``compare_planner``), written to ``baselines.json``."""
    cfg, env = experiment.cfg, experiment.eval_env
    if not cfg.compare_baselines or not hasattr(env, "tasks"):
        return {}
    rows = references(env, cfg.seed + 1, cfg.trainer.eval_episodes,
                      cfg.get("compare_planner", False))  # fmt: skip
    (experiment.run_dir / "baselines.json").write_text(json.dumps(rows, indent=2))
    return rows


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
