"""The state-value critic of CADRL (SPEC 4, paper IV-B.1: 2 x 256, regressed on GAE targets)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from torch import nn
from torchrl.modules import ValueOperator

from uav_torchrl.errors import ConfigError
from uav_torchrl.modules.networks import DirectWrite, make_mlp

STATE_VALUE = "state_value"


class ValueNetwork(DirectWrite, ValueOperator):
    """``ValueOperator`` with :class:`~uav_torchrl.modules.networks.DirectWrite`."""


def make_critic(
    observation_dim: int,
    cells: Sequence[int] = (256, 256),
    activation: str = "relu",
    *,
    device: torch.device | str | None = None,
) -> ValueOperator:
    """``V(s)``: reads ``"observation"`` ``[*B, observation_dim]``, writes ``"state_value"``
    ``[*B, 1]`` (``agent.critic``'s default ``_target_``)."""
    net = make_mlp(observation_dim, cells, out_features=1, activation=activation, device=device)
    return ValueNetwork(net, in_keys=["observation"], out_keys=[STATE_VALUE])


def as_critic(module: nn.Module, device: torch.device | str | None = None) -> TensorDictModule:
    """What an ``agent.critic`` component returned, as the critic the losses use: a plain
    ``nn.Module`` ``observation [*B, D] -> [*B, 1]`` is wrapped in a ``ValueOperator``; a
    ``TensorDictModule`` must read ``"observation"`` and write ``"state_value"`` (the critic's
    regression, MLCADRL's baseline and the warm start call its ``.module`` on the observation
    tensor). Moved to ``device``."""
    if not isinstance(module, nn.Module):
        raise ConfigError("critic._target_", type(module).__name__,
                          "a factory returning an nn.Module", "returned no module")  # fmt: skip
    if not isinstance(module, TensorDictModuleBase):
        module = ValueNetwork(module, in_keys=["observation"], out_keys=[STATE_VALUE])
    elif not isinstance(module, TensorDictModule) or (
        list(module.in_keys) != ["observation"] or list(module.out_keys) != [STATE_VALUE]
    ):
        raise ConfigError(
            "critic._target_", type(module).__name__,
            f"a TensorDictModule with in_keys ['observation'] and out_keys ['{STATE_VALUE}'], "
            "or a plain nn.Module [*B, D] -> [*B, 1]",
            f"returned a module with in_keys {module.in_keys} and out_keys {module.out_keys}",
        )  # fmt: skip
    return module.to(device) if device is not None else module
