"""Checkpoints: modules, optimizers, RNG states and counters in one ``torch.save`` file that
loads with ``torch.load(weights_only=True)``; written atomically, validated on load."""

from __future__ import annotations

import copy
import os
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch

from uav_torchrl.components import upgraded

FORMAT = "uav_torchrl-checkpoint-v1"
REQUIRED = ("format", "iteration", "frames", "agent", "rng", "config")
SHOWN_JOBS = 5  # job dirs a "this is a sweep's dir" error names


class CheckpointError(ValueError):
    """A checkpoint that is missing, corrupt, or does not match the run."""


def rng_state() -> dict[str, Any]:
    """torch (CPU and CUDA), numpy and Python RNG states, in weights_only-safe types."""
    state: dict[str, Any] = {"torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    np_state = np.random.get_state()
    state["numpy"] = {"keys": torch.from_numpy(np_state[1].astype(np.int64)), "pos": np_state[2],
                      "has_gauss": np_state[3], "cached": np_state[4]}  # fmt: skip
    py = random.getstate()
    state["python"] = {"version": py[0], "state": list(py[1]), "gauss": py[2]}
    return state


def set_rng_state(state: dict[str, Any]) -> None:
    """Restores what :func:`rng_state` saved."""
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
    n = state["numpy"]
    np.random.set_state(("MT19937", n["keys"].numpy().astype(np.uint32), n["pos"],
                         n["has_gauss"], n["cached"]))  # fmt: skip
    p = state["python"]
    random.setstate((p["version"], tuple(p["state"]), p["gauss"]))


def save_checkpoint(path: Path, payload: dict[str, Any]) -> None:
    """Writes ``payload`` (plus the format tag) to ``path`` atomically: a kill mid-write leaves the
    previous checkpoint intact. A tensor that views part of a larger storage is written as its
    own copy: ``torch.save`` writes a view's whole storage (the filled rows of a replay buffer
    would otherwise cost its whole preallocated capacity: 38 MB instead of 0.5 MB for 2000 of
    100k DQN transitions)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save({"format": FORMAT, **_compact(payload)}, tmp)
    os.replace(tmp, path)


def _compact(tree: Any) -> Any:
    """``tree`` with every tensor that views a larger storage replaced by a copy of its own."""
    if isinstance(tree, torch.Tensor):
        whole = tree.untyped_storage().nbytes()
        return tree.clone() if whole > tree.numel() * tree.element_size() else tree
    if isinstance(tree, dict):  # a copy of the same type (a state_dict keeps its _metadata)
        changed = {k: c for k, v in tree.items() if (c := _compact(v)) is not v}
        if changed:
            tree = copy.copy(tree)
            tree.update(changed)
        return tree
    if isinstance(tree, list | tuple) and not isinstance(tree, torch.Size):
        items = [_compact(v) for v in tree]
        if any(c is not v for c, v in zip(items, tree, strict=True)):
            return items if isinstance(tree, list) else tuple(items)
    return tree


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Loads and checks a checkpoint; raises :class:`CheckpointError` naming the problem. Its
    agent config reads as today's (:func:`uav_torchrl.components.upgraded`), so a run from
    before the agents' components resumes, and compares with a composed config, as a new one."""
    if not path.is_file():
        run_dir = path.parents[1] if path.parent.name == "checkpoints" else path.parent
        jobs = sorted(p.parents[1].name for p in run_dir.glob("*/checkpoints/last.pt"))
        if jobs:  # a sweep's dir: its job folders are the run dirs
            shown = ", ".join(jobs[:SHOWN_JOBS]) + (", ..." if len(jobs) > SHOWN_JOBS else "")
            raise CheckpointError(
                f"{run_dir} is a sweep's dir, not a run's: give one of its job dirs, quoted as "
                f"'<key>=\"{run_dir}/<job>\"' (a job's name holds = and ,): {shown}"
            )
        raise CheckpointError(
            f"checkpoint {path} does not exist: give a train run's dir (it holds "
            "checkpoints/last.pt once the run has written its first checkpoint)"
        )
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises several types for truncated or foreign files
        raise CheckpointError(  # torch's own message runs to dozens of lines
            f"checkpoint {path} is corrupt or not a torch file ({type(err).__name__}): give "
            "a train run's dir or its checkpoints/last.pt"
        ) from err
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {path} is not a {FORMAT} file")
    missing = [k for k in REQUIRED if k not in payload]
    if missing:
        raise CheckpointError(f"checkpoint {path} lacks {missing}")
    config = payload.get("config")
    if isinstance(config, dict) and isinstance(config.get("agent"), dict):
        config["agent"] = upgraded(config["agent"])  # written before the agents' components
    return payload


def config_mismatch(
    saved: dict, current: dict, ignore: tuple[str, ...] = (), absent: dict[str, Any] | None = None
) -> list[str]:
    """Dotted keys whose values differ between two nested config dicts (``ignore`` prefixes are
    skipped): a resumed run must train the same thing. ``absent`` gives the value a key had
    before it existed (a checkpoint's config without it is read with that value)."""
    out: list[str] = []
    absent = absent or {}

    def walk(a: Any, b: Any, prefix: str) -> None:
        if prefix and any(prefix == p or prefix.startswith(p + ".") for p in ignore):
            return
        if isinstance(a, dict) and isinstance(b, dict):
            for key in sorted(set(a) | set(b)):
                name = f"{prefix}.{key}" if prefix else str(key)
                walk(a.get(key, absent.get(name)), b.get(key), name)
        elif a != b:
            out.append(f"trained with {prefix}={a!r}, now {b!r}")

    walk(saved, current, "")
    return out
