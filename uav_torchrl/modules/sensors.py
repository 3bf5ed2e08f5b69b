"""A schedule head that scores every sensor with one shared network (``schedule_head:
per_sensor``), an option beyond the paper's actor.

The paper's schedule head is a linear layer on the trunk: it must learn the same rule ("an SN
that holds a packet, with a high AoI, close by") once per sensor index. :class:`SensorScorer`
applies one small MLP to each sensor's own features (and the UAV's), so what it learns about one
sensor holds for all; its scores are added to the linear head's logits of SNs ``1..N``.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from uav_torchrl.envs.dynamics import observation_layout
from uav_torchrl.modules.networks import make_mlp, small_linear

_PER_SENSOR = ("sn_age", "sn_has", "uav_age", "uav_has", "aoi")
_SHARED = ("speed", "cos", "sin", "energy", "mode", "t")


class SensorScorer(nn.Module):
    """``observation [*B, 7 N + 8] -> scores [*B, N]``, one MLP shared by the sensors.

    Each sensor's input is its relative position ``(dx_n, dy_n)``, its five features (``Y / T``,
    ``sn_has``, ``U / T``, ``uav_has``, ``delta / T``), the UAV's own features (speed, heading,
    energy, mode, ``t / T``) and the DC's relative position: 15 numbers.

    Args:
        n_max: ``N_max`` of the env.
        cells: hidden widths of the shared MLP.
        activation: its activation.
    """

    def __init__(self, n_max: int, cells: Sequence[int] = (64, 64), activation: str = "relu"):
        super().__init__()
        layout = observation_layout(n_max)

        def columns(name: str, skip_dc: bool = False) -> Tensor:
            s = layout[name]
            return torch.arange(s.start + int(skip_dc), s.stop)

        per_sensor = [columns("dx", True), columns("dy", True), *map(columns, _PER_SENSOR)]
        shared = [columns(n) for n in _SHARED] + [columns("dx")[:1], columns("dy")[:1]]
        self.register_buffer("sensor_index", torch.stack(per_sensor, -1), persistent=False)
        self.register_buffer("shared_index", torch.cat(shared), persistent=False)
        width = self.sensor_index.shape[-1] + self.shared_index.numel()
        self.trunk = make_mlp(width, cells, activation=activation)
        self.score = small_linear(list(cells)[-1], 1)

    def forward(self, observation: Tensor) -> Tensor:
        """The MLP of ``[sensor's features, shared features]`` per sensor; its first layer is
        applied to the two parts apart (the shared part once per state, not once per sensor):
        the same function and parameters, with about half the first layer's arithmetic."""
        sensors = observation[..., self.sensor_index]  # [*B, N, 7]
        shared = observation[..., self.shared_index]  # [*B, 8]
        first, k = self.trunk[0], self.sensor_index.shape[-1]
        hidden = F.linear(sensors, first.weight[:, :k]) + F.linear(
            shared, first.weight[:, k:], first.bias
        ).unsqueeze(-2)  # fmt: skip
        for layer in list(self.trunk)[1:]:
            hidden = layer(hidden)
        return self.score(hidden).squeeze(-1)
