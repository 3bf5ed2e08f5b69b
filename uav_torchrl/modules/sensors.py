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


class SensorMLP(nn.Module):
    """``observation [*B, 7 N + 8] -> [*B, N, width]``: one MLP applied to every sensor.

    Each sensor's input is its relative position ``(dx_n, dy_n)``, its five features (``Y / T``,
    ``sn_has``, ``U / T``, ``uav_has``, ``delta / T``), the UAV's own features (speed, heading,
    energy, mode, ``t / T``) and the DC's relative position: 15 numbers.

    Args:
        n_max: ``N_max`` of the env.
        cells: hidden widths of the shared MLP (the last is ``width``).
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

    def embed(self, observation: Tensor) -> Tensor:
        """The MLP of ``[sensor's features, shared features]`` per sensor ``[*B, N, width]``;
        its first layer is applied to the two parts apart (the shared part once per state, not
        once per sensor): the same function and parameters, with about half the first layer's
        arithmetic."""
        # index_select of the flat columns, not observation[..., index]: the same values and
        # gradients (every column is taken once) at about half the cost
        n, k = self.sensor_index.shape
        sensors = observation.index_select(-1, self.sensor_index.reshape(-1))
        sensors = sensors.unflatten(-1, (n, k))  # [*B, N, 7]
        shared = observation.index_select(-1, self.shared_index)  # [*B, 8]
        first = self.trunk[0]
        hidden = F.linear(sensors, first.weight[:, :k]) + F.linear(
            shared, first.weight[:, k:], first.bias
        ).unsqueeze(-2)  # fmt: skip
        for layer in list(self.trunk)[1:]:
            hidden = layer(hidden)
        return hidden

    forward = embed


class SensorScorer(SensorMLP):
    """``observation [*B, 7 N + 8] -> scores [*B, N]``: :class:`SensorMLP` and one linear
    score, shared by the sensors (``schedule_head: per_sensor``)."""

    def __init__(self, n_max: int, cells: Sequence[int] = (64, 64), activation: str = "relu"):
        super().__init__(n_max, cells, activation)
        self.score = small_linear(list(cells)[-1], 1)

    def forward(self, observation: Tensor) -> Tensor:
        return self.score(self.embed(observation)).squeeze(-1)


class SensorAttention(nn.Module):
    """``observation [*B, 7 N + 8], schedule_mask [*B, N + 1] -> [*B, heads (width + 3)]``:
    attention pooling over the sensors (``actor.encoder: attention``, beyond the paper).

    One MLP shared by the sensors embeds each sensor's 15 numbers (:class:`SensorMLP`) plus
    its relative position in the UAV's own frame (rotated by the heading) and its distance;
    each of ``heads`` attention heads scores the sensors (padded sensors masked out) and pools
    their embeddings and egocentric positions by the softmax of its scores. The trunk gets the
    pooled values beside the observation, so a head that attends to "the stalest SN holding a
    packet" hands the move head that SN's bearing directly, which a trunk on the flat
    observation has to work out from 2 N coordinates and the heading.

    Args:
        n_max: ``N_max`` of the env.
        cells: hidden widths of the shared MLP (its last is the embedding's ``width``).
        heads: attention heads.
        activation: the MLP's activation.
    """

    def __init__(self, n_max: int, cells: Sequence[int] = (64, 64), heads: int = 2,
                 activation: str = "relu") -> None:  # fmt: skip
        super().__init__()
        self.features = SensorMLP(n_max, cells, activation)
        layout = observation_layout(n_max)
        self.dx, self.dy = layout["dx"].start + 1, layout["dy"].start + 1
        self.cos, self.sin, self.n_max = layout["cos"].start, layout["sin"].start, n_max
        width = list(cells)[-1]
        self.ego = nn.Linear(3, width)  # the egocentric position enters the embedding
        self.attend = nn.Linear(width, heads)
        self.out_features = heads * (width + 3)

    def forward(self, observation: Tensor, schedule_mask: Tensor) -> Tensor:
        n = self.n_max
        dx, dy = observation[..., self.dx : self.dx + n], observation[..., self.dy : self.dy + n]
        cos = observation[..., self.cos : self.cos + 1]
        sin = observation[..., self.sin : self.sin + 1]
        ego = torch.stack([dx * cos + dy * sin, dy * cos - dx * sin, torch.hypot(dx, dy)], -1)
        hidden = self.features.embed(observation) + self.ego(ego)  # [*B, N, width]
        logits = self.attend(hidden).masked_fill(~schedule_mask[..., 1:, None], -torch.inf)
        weights = torch.softmax(logits, -2).nan_to_num(0.0)  # [*B, N, heads]; no SN: zeros
        pooled = torch.einsum("...nh,...nw->...hw", weights, torch.cat([hidden, ego], -1))
        return pooled.flatten(-2)
