"""``resume=RUN_DIR``: the config of a resumed run is the one its checkpoint was trained with;
command-line overrides apply only to the keys that may change (:data:`RESUMABLE`), and an
override of any other key to another value is an error naming the config group choice that
differs, then the keys and both values. ``existing=``: what a train run does in a run dir that
already holds a run (:func:`existing_action`)."""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import DictConfig, OmegaConf

from uav_torchrl.training.checkpoint import CheckpointError, load_checkpoint
from uav_torchrl.training.logging import read_rows

# Config keys a resumed run may change (budgets, logging, where it runs).
RESUMABLE = (
    "resume",
    "existing",
    "device",
    "trainer.ray",  # where the Ray workers run (a local instance or a cluster), like device
    "compare_baselines",
    "compare_planner",
    "logger",
    "trainer.name",
    "trainer.total_frames",
    "trainer.progress",
    "trainer.eval_at_start",
    "trainer.eval_interval",
    "trainer.checkpoint_interval",
    "trainer.eval_episodes",
    "env.kernel",  # the same slot (floats may round differently)
    "trainer.compile_policy",  # the same policy (compiled sampling draws other random numbers)
    "agent.loss.fvp",  # the same Fisher-vector products
)
# The values of config keys added after a checkpoint was written, for resuming it.
ABSENT = {
    "env.kernel": "torch",
    "trainer.stagger": False,
    "trainer.collector": "single",
    "trainer.workers": 2,
    "agent.actor.schedule_head": "linear",
    "agent.actor.scorer_cells": [64, 64],
    "agent.actor.encoder": "none",
    "agent.actor.attention_heads": 2,
    "agent.q_head": "flat",  # DQN's
    "agent.discrete": "argmax",  # DDPG's
    "agent.temperature": 1.0,
    "agent.critic_schedule_head": "linear",
    "agent.value_estimator": "gae",  # CADRL's
}
_MISSING = object()
# existing=: refuse (the default: a one-line error) | continue (keep a finished run, resume a
# checkpointed one; the studies') | overwrite (delete the earlier run's files, train anew)
EXISTING = ("refuse", "continue", "overwrite")
# A run dir holding any of these holds a run.
RUN_FILES = ("checkpoints/last.pt", "metrics.csv", "eval.json")
# What a train run writes (``existing=overwrite`` deletes them; its log file is emptied).
RUN_OUTPUTS = ("checkpoints/last.pt", "metrics.csv", "eval.json", "baselines.json")
SHOWN_CONFLICTS = 5  # keys named in a resume conflict (after the config group choices)
# Groups of the global package that name no key of their own, and the config node each one
# sets: budget=<name> selects trainer=<name> (conf/budget/), so a resume compares it as that.
GLOBAL_GROUPS = {"budget": "trainer"}


def is_resumable(key: str) -> bool:
    """Whether the dotted config ``key`` may change when a run is resumed."""
    return any(key == p or key.startswith(p + ".") for p in RESUMABLE)


def checkpoint_path(run_dir: Path) -> Path:
    """``RUN_DIR/checkpoints/last.pt`` (a path to a ``.pt`` file is taken as it is)."""
    return run_dir if run_dir.suffix == ".pt" else run_dir / "checkpoints" / "last.pt"


def resumed_config(
    cfg: DictConfig, overrides: Iterable[str], groups: Mapping[str, Any] | Iterable[str]
) -> tuple[DictConfig, dict[str, Any]]:
    """The config to resume ``cfg.resume`` with, and its checkpoint.

    Args:
        cfg: the config Hydra composed for this command (its defaults plus ``overrides``).
        overrides: the command line's overrides (Hydra's ``overrides.task``).
        groups: the config group choices (Hydra's ``runtime.choices``), or their names: an
            override of a group (``trainer=smoke``) stands for every key under it, and a
            choice other than the checkpoint's (``choices``, saved since issue 22) is named
            first.

    Raises:
        CheckpointError: the run dir has no readable checkpoint, or an override changes a key
            that must stay as it was. The one-line message names the differing group choices
            (``this run was trained with agent=cadrl; you passed agent=dqn``), then at most
            :data:`SHOWN_CONFLICTS` keys with both values.
    """
    run_dir = Path(cfg.resume)
    checkpoint = load_checkpoint(checkpoint_path(run_dir))
    saved: dict[str, Any] = checkpoint["config"]
    current = OmegaConf.to_container(cfg, resolve=True)
    merged = OmegaConf.create(saved)
    chosen = dict(groups) if isinstance(groups, Mapping) else {}
    was_chosen: dict[str, Any] = checkpoint.get("choices") or {}
    choices, keys = [], []  # conflicts: group choices; keys (overridden keys before groups')
    for name, key in sorted(_touched(overrides, set(groups)), key=lambda t: t[0] in groups):
        differ = []
        leaves = set(_leaves(_get(current, key), key)) | set(_leaves(_get(saved, key), key))
        for leaf in sorted(leaves):
            now, then = _get(current, leaf), _get(saved, leaf)
            then = ABSENT.get(leaf, _MISSING) if then is _MISSING else then
            if is_resumable(leaf):
                if now is not _MISSING:
                    OmegaConf.update(merged, leaf, now, force_add=True)
            elif now != then:
                differ.append(f"{leaf}={_shown(now)} (the run was trained with {_shown(then)})")
        if differ and name in was_chosen and name in chosen and was_chosen[name] != chosen[name]:
            then = f"{name}={was_chosen[name]}"
            if was_chosen[name] is None and name in GLOBAL_GROUPS:  # no budget=: its trainer=
                then = f"{GLOBAL_GROUPS[name]}={was_chosen.get(GLOBAL_GROUPS[name])}"
            choices.append((then, f"{name}={chosen[name]}"))
        keys += differ
    if choices or keys:
        raise CheckpointError(
            f"cannot resume {run_dir} with other values: {_conflicts(choices, keys)}. Only "
            f"{', '.join(RESUMABLE[1:])} may change when resuming; start a new run to train "
            "with other values"
        )
    merged.resume = str(run_dir)
    return merged, checkpoint


def _conflicts(choices: list[tuple[str, str]], keys: list[str]) -> str:
    parts = []
    if choices:
        then, now = (" and ".join(c[i] for c in choices) for i in (0, 1))
        parts.append(f"this run was trained with {then}; you passed {now}")
    parts += keys[:SHOWN_CONFLICTS]
    more = len(keys) - SHOWN_CONFLICTS
    return "; ".join(parts) + (f"; and {more} more keys" if more > 0 else "")


def _shown(value: Any) -> str:
    return "(absent)" if value is _MISSING else repr(value)


def resumed_choices(checkpoint: dict[str, Any], chosen: Mapping[str, Any]) -> dict | None:
    """The config group choices a resumed run goes on with: the checkpoint's, with those of
    the groups that may change (``logger``) as this command chose them; None for a checkpoint
    that predates saving them."""
    saved = checkpoint.get("choices")
    if saved is None:
        return None
    return {**saved, **{g: c for g, c in chosen.items() if is_resumable(g.replace("/", "."))}}


def _touched(overrides: Iterable[str], groups: set[str]) -> list[tuple[str, str]]:
    """``(name, dotted key)`` of each override: a key for itself, a group for its package (a
    :data:`GLOBAL_GROUPS` group for the node it sets)."""
    keys = []
    for override in OverridesParser.create().parse_overrides(list(overrides)):
        name = override.key_or_group
        if name.startswith("hydra") or name == "resume":
            continue
        key = name.replace("/", ".") if name in groups else name
        keys.append((name, GLOBAL_GROUPS.get(name, key)))
    return keys


def _get(tree: Any, key: str) -> Any:
    for part in key.split("."):
        if not isinstance(tree, dict) or part not in tree:
            return _MISSING
        tree = tree[part]
    return tree


def _leaves(tree: Any, prefix: str) -> Iterator[str]:
    if tree is _MISSING:
        return
    if isinstance(tree, dict) and tree:
        for k, v in tree.items():
            yield from _leaves(v, f"{prefix}.{k}")
    else:
        yield prefix


def with_resumable_keys(resumed: DictConfig, composed: DictConfig) -> DictConfig:
    """``resumed`` with every :data:`RESUMABLE` key (budgets, logging, placement) taken from
    ``composed``: what a study launched again (``existing=continue``) resumes its jobs with, so
    that a budget changed in a preset file reaches them, not only one given on the command
    line. The other keys stay the checkpoint's."""
    current = OmegaConf.to_container(composed, resolve=True)
    for key in RESUMABLE[1:]:
        value = _get(current, key)
        if value is not _MISSING:
            OmegaConf.update(resumed, key, value, force_add=True, merge=False)
    return resumed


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
    point's log, which Hydra has opened to append): its checkpoint, ``metrics.csv``,
    ``eval.json``, ``baselines.json``, wandb's offline runs and the CSV and TensorBoard
    loggers' folders of its name (``exp_name``, else the run dir's name). Other files stay, in
    those folders too, and a folder is removed only when that leaves it empty."""
    name = exp_name or run_dir.name
    owned = [run_dir / n for n in RUN_OUTPUTS]
    owned += [
        run_dir / "checkpoints" / "last.pt.tmp",
        run_dir / "metrics.csv.tmp",
        run_dir / "eval.json.tmp",
        run_dir / "csv" / name,
        run_dir / "tensorboard" / name,
    ]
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
