"""How train runs are found and named: a sweep's job folders, a results table's rows and a
report's lines, from the overrides and config group choices Hydra keeps in a run's ``.hydra/``.

- A job folder (``<job number>_<overrides>``) leaves out the keys that do not change what a run
  learns (:data:`UNLEARNED`), and the study and budget its sweep dir already names
  (:func:`dirname_excludes`, Hydra's ``override_dirname.exclude_keys``).
- A results row is the agent and its update rule: ``cadrl (trpo)`` (:func:`agent_label`).
- A report's line is that name and the overrides in which the reported runs differ, without
  the seed (runs of one line are its seeds), the swept key and :data:`UNLEARNED`
  (:func:`labels`); a run without Hydra's record is its folder's name.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

# Config keys that do not change what a run learns (its logging, progress, placement, what is
# printed beside it, what happens to an earlier run in its dir).
UNLEARNED = ("logger", "trainer.progress", "device", "compare_baselines", "compare_planner",
             "existing", "resume")  # fmt: skip
# The study and the budget: a study's sweep dir names both (outputs/experiments/<study>/<budget>).
STUDY = ("experiment", "budget")
# The config groups a results row names (:func:`agent_label`).
NAMED_GROUPS = ("agent", "agent/loss")


def dirname_excludes(*extra: str) -> list[str]:
    """The override keys a job folder's name leaves out (Hydra's
    ``hydra.job.config.override_dirname.exclude_keys``, through the ``uav_dirname_excludes``
    resolver): the study, the budget, :data:`UNLEARNED` and a study's ``extra`` keys."""
    return [*STUDY, *UNLEARNED, *extra]


def agent_label(choices: Mapping[str, Any] | None, name: str) -> str:
    """A results row's name: the agent ``name`` and its update rule (the ``agent/loss`` choice)
    when it has one, ``cadrl (ppo)``; ``name`` alone when the choices are unknown."""
    loss = (choices or {}).get("agent/loss")
    return f"{name} ({loss})" if loss else name


def overrides_of(run: Path) -> tuple[list[str], int]:
    """The command-line overrides of a run dir (``.hydra/overrides.yaml``) without the seed,
    the study, the budget and :data:`UNLEARNED`, and its seed (from them, else its config, else
    0)."""
    path = run / ".hydra" / "overrides.yaml"
    overrides = OmegaConf.to_container(OmegaConf.load(path)) if path.is_file() else []
    kept, seed = [], None
    for item in overrides:
        key = key_of(item)
        if key == "seed":
            seed = int(item.partition("=")[2])
        elif key not in STUDY + UNLEARNED and not key.startswith("hydra."):
            kept.append(item)
    if seed is None:
        config = run / ".hydra" / "config.yaml"
        seed = int(OmegaConf.load(config).get("seed", 0)) if config.is_file() else 0
    return kept, seed


def key_of(override: str) -> str:
    """The key (or group) of an override: ``agent/loss`` of ``agent/loss=ppo``."""
    return override.lstrip("+~").partition("=")[0]


def choices_of(run: Path) -> dict[str, Any] | None:
    """The config group choices of a run dir (``.hydra/hydra.yaml``), None without them."""
    path = run / ".hydra" / "hydra.yaml"
    if not path.is_file():
        return None
    choices = OmegaConf.select(OmegaConf.load(path), "hydra.runtime.choices")
    return None if choices is None else OmegaConf.to_container(choices)


def labels(runs: Sequence[Path], without: str | None = None) -> dict[Path, str]:
    """Each run's line in a report of ``runs``: its agent and update rule, then the overrides
    in which the runs differ (module docstring), without the key ``without`` (a sweep's x axis):
    ``cadrl (trpo), agent.loss.max_kl=0.02``; ``defaults`` for a run that has Hydra's record but
    no name, else its folder's name."""
    kept = {run: overrides_of(run)[0] for run in runs}
    common = set.intersection(*(set(k) for k in kept.values())) if kept else set()
    out = {}
    for run in runs:
        choices = choices_of(run) or {}
        named = [g for g in NAMED_GROUPS if g in choices and g != without]
        varying = [o for o in kept[run] if o not in common and key_of(o) not in (*named, without)]
        text = ", ".join(p for p in (_name(choices, named), ",".join(varying)) if p)
        has_hydra = (run / ".hydra" / "overrides.yaml").is_file()
        out[run] = text or ("defaults" if has_hydra else run.name)
    return out


def _name(choices: Mapping[str, Any], named: Sequence[str]) -> str:
    """The :data:`NAMED_GROUPS` part of a label: :func:`agent_label` of the ``named`` choices."""
    loss = {"agent/loss": choices["agent/loss"]} if "agent/loss" in named else None
    if "agent" in named:
        return agent_label(loss, choices["agent"])
    return choices["agent/loss"] if loss else ""


def _job_order(path: Path) -> list[int | str]:
    """Sort key of a folder name with its numbers compared as numbers: Hydra's job folders
    (``<job number>_<overrides>``) in the sweep's order, ``2_...`` before ``10_...``."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path.name)]


def run_dirs(path: Path) -> list[Path]:
    """``path`` if it is a run dir (it holds ``metrics.csv``), else its job folders that are."""
    if (path / "metrics.csv").is_file():
        return [path]
    found = (
        sorted((p for p in path.glob("*") if (p / "metrics.csv").is_file()), key=_job_order)
        if path.is_dir()
        else []
    )
    if not found:
        raise ValueError(f"{path} is neither a run dir nor a multirun dir of run dirs")
    return found
