"""Target-network updates of the off-policy agents, as fast as their arithmetic.

TorchRL's ``SoftUpdate.step`` rebuilds ``.data`` TensorDicts of the sources and the targets at
every call and lerps them one TensorDict at a time: about 0.5 ms of each UAV DQN update (14
parameter pairs), ten times the lerp itself. :func:`target_step` lists the pairs once and makes
the same ``target.lerp_(source, 1 - eps)`` one ``torch._foreach_lerp_`` call, so the targets are
bit for bit TorchRL's; any other updater (``HardUpdate``, a user's ``agent.target``) keeps its
own ``step``.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torchrl.objectives import SoftUpdate
from torchrl.objectives.utils import TargetNetUpdater


def target_pairs(updater: TargetNetUpdater) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    """``(targets, sources)``: the updater's target leaves and, at the same positions, the
    parameters they follow (TorchRL keys a target ``("target_<name>", *rest)`` beside its source
    ``(<name>, *rest)``)."""
    targets, sources = [], []
    for key, source in updater._sources.items(True, True):
        key = key if isinstance(key, tuple) else (key,)
        targets.append(updater._targets.get((f"target_{key[0]}", *key[1:])))
        sources.append(source)
    return targets, sources


def target_step(updater: TargetNetUpdater) -> Callable[[], None]:
    """What the agent calls after each gradient step: for TorchRL's ``SoftUpdate`` itself (not a
    subclass, whose ``step`` may do more) one ``_foreach_lerp_`` over :func:`target_pairs`, else
    ``updater.step``."""
    if type(updater) is not SoftUpdate:
        return updater.step
    targets, sources = target_pairs(updater)
    weight = 1 - updater.eps  # SoftUpdate._step's own weight (not tau: 1 - (1 - tau) may differ)

    def step() -> None:
        with torch.no_grad():
            torch._foreach_lerp_(targets, sources, weight)

    return step
