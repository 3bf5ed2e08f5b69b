"""Standard gymnasium tasks as batched TorchRL envs (``env=gym env.id=CartPole-v1``), so the same
agents and trainer run on them; used to validate TRPO against published results."""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from functools import partial

import gymnasium
import torch
from torchrl.envs import EnvBase, GymEnv, SerialEnv


def make_gym_env(
    id: str, batch_size: Sequence[int] | int = 1, seed: int | None = None,
    device: torch.device | str | None = None,
) -> EnvBase:  # fmt: skip
    """``B`` copies of the gymnasium task ``id`` in a ``SerialEnv`` (batch ``[B]``), discrete
    actions as integer indices; ``max_episode_steps`` is the task's time limit.

    ``id="module:EnvId"`` imports ``module`` first (which registers ``EnvId``), as
    ``gymnasium.make`` does: a user's own gymnasium env."""
    module, _, name = id.rpartition(":")
    if module:
        try:
            importlib.import_module(module)
        except ImportError as err:
            raise ValueError(f"env.id={id!r}: cannot import {module!r} ({err})") from err
    try:
        spec = gymnasium.spec(name)
    except gymnasium.error.Error as err:
        raise ValueError(f"env.id={id!r} is not a registered gymnasium id: {err}") from err
    num = batch_size if isinstance(batch_size, int) else int(batch_size[0])
    env = SerialEnv(num, partial(GymEnv, name, categorical_action_encoding=True, device=device))
    env.max_episode_steps = spec.max_episode_steps or 1000
    env.env_id = id  # what the agents' errors name
    if seed is not None:
        env.set_seed(seed)
    return env
