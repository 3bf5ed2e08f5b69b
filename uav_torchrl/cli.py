"""What the Hydra entry points (``train``, ``evaluate``, ``meta_test``) share: the packaged config
dir, the config resolvers their run dirs and help pages use, and :func:`entry_point`, which turns
a user's mistake into one line and an exit status (``errors.EXIT_*``).

Resolvers (registered on import, before Hydra composes a config):

- ``${uav_run_dir:RESUME,DEFAULT}``: the resumed run's dir, else ``DEFAULT`` (a resumed run
  writes into its own dir, not into a new empty one).
- ``${uav_output_subdir:RESUME}``: ``.hydra``, or none when resuming (the run dir keeps the
  config it was started with).
- ``${uav_flat:TEXT}``: ``TEXT`` with ``/`` as ``-`` (a multirun job over ``agent/loss=ppo``
  gets one flat folder).
- ``${uav_groups:GROUP,...}``: the options of each config group with their one-line summaries
  (an entry point's ``--help`` lists its own groups only).
- ``${uav_mul:A,B,...}``, ``${uav_sum:A,B,...}``: products and sums of ints (an agent's budget
  in its own units, e.g. meta-iterations, as trainer frames).
"""

from __future__ import annotations

import functools
import logging
import os
import shutil
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from uav_torchrl.errors import EXIT_BAD_INPUT, EXIT_DIVERGED, TrainingDivergedError, user_error

CONF_DIR = Path(__file__).resolve().parent / "conf"
log = logging.getLogger("uav_torchrl")
# What a run dir holds before the run has produced anything: a failed start removes such a dir.
_START_ONLY = {".hydra", "wandb", "csv", "tensorboard"}


def group_options(group: str) -> list[tuple[str, str]]:
    """``(option, summary)`` of a config group: its YAML files and their first comment line."""
    folder = CONF_DIR / group
    if not folder.is_dir():
        raise ValueError(f"config group {group!r} does not exist under {CONF_DIR}")
    out = []
    for path in sorted(folder.glob("*.yaml")):
        first = path.read_text().splitlines()[0] if path.stat().st_size else ""
        out.append((path.stem, first.removeprefix("#").strip() if first.startswith("#") else ""))
    return out


def _groups_help(*groups: str) -> str:
    lines = []
    for group in groups:
        lines.append(f"{group}:")
        options = group_options(group)
        width = max(len(name) for name, _ in options)
        lines += [f"  {name:<{width}}  {summary}".rstrip() for name, summary in options]
    return "\n".join(lines)


def _register_resolvers() -> None:
    resolvers: dict[str, Callable[..., Any]] = {
        "uav_run_dir": lambda resume, default: str(resume) if resume else default,
        "uav_output_subdir": lambda resume: None if resume else ".hydra",
        "uav_flat": lambda text: str(text).replace("/", "-"),
        "uav_groups": _groups_help,
        "uav_mul": lambda *xs: functools.reduce(lambda a, b: a * b, (int(x) for x in xs), 1),
        "uav_sum": lambda *xs: sum(int(x) for x in xs),
    }
    for name, fn in resolvers.items():
        if not OmegaConf.has_resolver(name):
            OmegaConf.register_new_resolver(name, fn)


_register_resolvers()


def entry_point(main: Callable[[DictConfig], Any]) -> Callable[[DictConfig], Any]:
    """Wraps a Hydra task function: an error the user can fix (a config value, a checkpoint, a
    run dir: ``ValueError`` and its kin, see :func:`uav_torchrl.errors.user_error`) prints one
    line on stderr and exits with ``EXIT_BAD_INPUT`` (``EXIT_DIVERGED`` for a run that turned
    non-finite); ``HYDRA_FULL_ERROR=1`` raises it with its traceback instead. A run dir that the
    failed start left empty (nothing but Hydra's files) is removed. Other errors are Hydra's
    (a traceback, exit 1)."""

    @functools.wraps(main)
    def wrapper(cfg: DictConfig) -> Any:
        try:
            return main(cfg)
        except Exception as err:
            found = user_error(err)
            if found is None or os.environ.get("HYDRA_FULL_ERROR") == "1":
                raise
            _remove_if_empty(cfg)
            print(f"error: {' '.join(str(found).split())}", file=sys.stderr)
            print("(set HYDRA_FULL_ERROR=1 for the traceback)", file=sys.stderr)
            sys.exit(EXIT_DIVERGED if isinstance(found, TrainingDivergedError) else EXIT_BAD_INPUT)

    return wrapper


def _remove_if_empty(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized() or cfg.get("resume"):
        return
    hc = HydraConfig.get()
    run_dir = Path(hc.runtime.output_dir)
    names = {p.name for p in run_dir.iterdir()} if run_dir.is_dir() else set()
    if names <= _START_ONLY | {f"{hc.job.name}.log"}:
        shutil.rmtree(run_dir, ignore_errors=True)
        parent, top = run_dir.parent.resolve(), Path.cwd().resolve()
        while parent != top and top in parent.parents and not any(parent.iterdir()):
            parent.rmdir()  # outputs/train/ made for this run alone
            parent = parent.parent
