"""Standard gymnasium tasks as batched TorchRL envs (``env=gym env.id=CartPole-v1``), so the same
agents and trainer run on them; used to validate TRPO against published results."""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from functools import partial

import gymnasium
import torch
from torchrl.envs import EnvBase, GymEnv, GymWrapper, SerialEnv

from uav_torchrl.errors import check_choice

VECTORIZE = ("serial", "sync")  # env.vectorize: how the B copies are batched


def make_gym_env(
    id: str, batch_size: Sequence[int] | int = 1, seed: int | None = None,
    device: torch.device | str | None = None, vectorize: str = "serial",
) -> EnvBase:  # fmt: skip
    """``B`` copies of the gymnasium task ``id`` (batch ``[B]``), discrete actions as integer
    indices; ``max_episode_steps`` is the task's time limit.

    ``vectorize``: ``serial``, TorchRL's ``SerialEnv`` of ``B`` ``GymEnv``s (one TorchRL step
    per copy and step); ``sync``, gymnasium's ``SyncVectorEnv`` of the ``B`` copies inside one
    ``GymWrapper`` (one TorchRL step for all: 0.23 ms a frame on CartPole against 0.38; the
    copies reset within the step that ends their episode, gymnasium's ``SAME_STEP``, whose
    final observations TorchRL puts in ``("next", "observation")``). The two seed the copies
    differently, so their episodes differ.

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
    check_choice("vectorize", vectorize, VECTORIZE)
    num = batch_size if isinstance(batch_size, int) else int(batch_size[0])
    if vectorize == "sync":
        vector = gymnasium.make_vec(name, num_envs=num, vectorization_mode="sync", vector_kwargs={
            "autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP})  # fmt: skip
        env = GymWrapper(vector, categorical_action_encoding=True, device=device)
    else:
        env = SerialEnv(num, partial(GymEnv, name, categorical_action_encoding=True,
                                     device=device))  # fmt: skip
    env.max_episode_steps = spec.max_episode_steps or 1000
    env.env_id = id  # what the agents' errors name
    if seed is not None:
        env.set_seed(seed)
    return env
