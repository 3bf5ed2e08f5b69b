"""The state-value critic of CADRL (SPEC 4, paper IV-B.1: 2 x 256, regressed on GAE targets)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torchrl.modules import ValueOperator

from uav_torchrl.modules.networks import DirectWrite, make_mlp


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
    ``[*B, 1]``."""
    net = make_mlp(observation_dim, cells, out_features=1, activation=activation, device=device)
    return ValueNetwork(net, in_keys=["observation"], out_keys=["state_value"])
