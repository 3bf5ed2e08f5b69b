"""``resume=RUN_DIR``: the config of a resumed run is the one its checkpoint was trained with;
command-line overrides apply only to the keys that may change (:data:`RESUMABLE`), and an
override of any other key to another value is an error naming the config group choice that
differs, then the keys and both values. What a train run does in a run dir that already holds
a run (``existing=``) is :mod:`uav_torchrl.training.run_dir`'s."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import DictConfig, OmegaConf

from uav_torchrl.training.checkpoint import CheckpointError, load_checkpoint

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
    "trainer.keep_checkpoints",
    "trainer.eval_episodes",
    "env.kernel",  # the same slot (floats may round differently)
    "trainer.compile_policy",  # the same policy (compiled sampling draws other random numbers)
    "trainer.compile_update",  # the same update (compiled, other rounding)
    "agent.loss.fvp",  # the same Fisher-vector products
)
# The values of config keys added after a checkpoint was written, for resuming it.
ABSENT = {
    "env.kernel": "torch",
    "trainer.keep_checkpoints": [],
    "trainer.stagger": False,
    "trainer.compile_update": False,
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


def kept_checkpoint(run_dir: Path, iteration: int) -> Path:
    """``RUN_DIR/checkpoints/iteration_<n>.pt``: the checkpoint of iteration ``n`` that
    ``trainer.keep_checkpoints`` keeps besides ``last.pt`` (a run's budget curve)."""
    return run_dir / "checkpoints" / f"iteration_{iteration:06d}.pt"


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
