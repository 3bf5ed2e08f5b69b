"""Encodings of the UAV task's compound action for the learned baselines (paper V-A): a flat
discrete grid (DQN), a relaxed continuous vector (DDPG) and discrete actions with continuous
parameters (P-DQN). Each maps its encoding onto the env's three action leaves (SPEC 1.2):
``("action", "move")`` ``[*B, 2]`` (speed m/s, turn rad), ``("action", "schedule")`` and
``("action", "offload")`` (int64 ``[*B]``).

The discrete choices of P-DQN and the flat grid are ``(schedule b, offload q)`` pairs, indexed
``2 b + q``; the env's ``"schedule_mask"`` ``[*B, N_max + 1]`` says which ``b`` exist.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from uav_torchrl.errors import check_choice, check_number, check_widths
from uav_torchrl.modules.networks import make_mlp, sampling
from uav_torchrl.modules.sensors import SensorScorer


def pair_mask(schedule_mask: Tensor) -> Tensor:
    """``[*B, N_max + 1]`` → ``[*B, 2 (N_max + 1)]``: which ``(b, q)`` pairs (index ``2 b + q``)
    exist."""
    return schedule_mask.repeat_interleave(2, dim=-1)


def scale_move(unit: Tensor, max_speed: float, max_turn: float) -> Tensor:
    """``[*B, 2]`` in ``[-1, 1]`` → ``(speed, turn)``: speed ``(u + 1) / 2 v_max``, turn
    ``u dphi_max``."""
    speed = (unit[..., :1] + 1) * (0.5 * max_speed)
    return torch.cat([speed, unit[..., 1:] * max_turn], -1)


class SensorScores(nn.Module):
    """``net(observation, *rest) [*B, n]`` plus, on every output that belongs to schedule value
    ``b >= 1``, the score of SN ``b`` from a :class:`~uav_torchrl.modules.SensorScorer` (one MLP
    shared by the sensors, CADRL's ``schedule_head: per_sensor``); outputs of schedule 0 and
    outputs that are no schedule choice get nothing added.

    Args:
        net: the unstructured network (the paper's).
        scorer: ``observation [*B, obs] -> [*B, N_max]``.
        schedule_of: ``[n]`` int, the schedule value of each output (0 for none).
    """

    def __init__(self, net: nn.Module, scorer: nn.Module, schedule_of: Tensor) -> None:
        super().__init__()
        self.net, self.scorer = net, scorer
        self.register_buffer("schedule_of", schedule_of.long(), persistent=False)

    def forward(self, observation: Tensor, *rest: Tensor) -> Tensor:
        scores = F.pad(self.scorer(observation), (1, 0))  # [*B, N_max + 1], schedule 0 scores 0
        # index_select, not scores[..., schedule_of]: the same values and gradients (the same
        # kernels' order of sums), at a fifth of advanced indexing's cost forward and backward
        return self.net(observation, *rest) + scores.index_select(-1, self.schedule_of)


def schedule_structure(net: nn.Module, schedule_head: str, schedule_of: Tensor, n_max: int,
                       scorer_cells: Sequence[int] = (64, 64),
                       device: torch.device | str | None = None) -> nn.Module:  # fmt: skip
    """``net`` as it is (``schedule_head="linear"``, the paper's networks) or with
    :class:`SensorScores` added (``"per_sensor"``, as CADRL's default actor)."""
    check_choice("schedule_head", schedule_head, ("per_sensor", "linear"))
    if schedule_head == "linear":
        return net
    scorer = SensorScorer(n_max, check_widths("scorer_cells", scorer_cells)).to(device)
    return SensorScores(net, scorer, schedule_of.to(device))


class FactoredQ(nn.Module):
    """A flat grid's Q-values from three heads on one trunk (``q_head: factored``, after
    Tavakoli et al.'s action branching with a shared value): ``Q(s, (m, p)) = V(s) + A_m(s) +
    A_p(s)``, each advantage centred over its own choices, for move ``m`` (``moves`` of them)
    and ``(schedule, offload)`` pair ``p`` (``pairs``), in the grid's order ``m * pairs + p``.

    Each transition trains the move's and the pair's advantage apart, so one learned speed is
    shared by every pair (the flat head learns each of its ``moves x pairs`` outputs alone); the
    greedy action is the best move with the best pair, the same argmax over the flat outputs.

    ``forward(observation [*B, in]) -> [*B, moves * pairs]``.
    """

    def __init__(self, in_features: int, cells: Sequence[int], moves: int, pairs: int,
                 activation: str = "relu",
                 device: torch.device | str | None = None) -> None:  # fmt: skip
        super().__init__()
        self.trunk = make_mlp(in_features, cells, activation=activation, device=device)
        width = list(cells)[-1]
        self.value = nn.Linear(width, 1, device=device)
        self.move = nn.Linear(width, moves, device=device)
        self.pair = nn.Linear(width, pairs, device=device)

    def forward(self, observation: Tensor) -> Tensor:
        h = self.trunk(observation)
        move, pair = self.move(h), self.pair(h)
        move = move - move.mean(-1, keepdim=True)
        pair = pair - pair.mean(-1, keepdim=True)
        q = self.value(h).unsqueeze(-1) + move.unsqueeze(-1) + pair.unsqueeze(-2)
        return q.flatten(-2)


class ActionGrid(nn.Module):
    """The paper's DQN action set: ``speed_levels`` speeds evenly in ``[0, v_max]`` x
    ``turn_levels`` turns evenly in ``[-dphi_max, dphi_max]`` x ``N_max + 1`` schedules x 2
    offloads, one flat index ``((s R + r)(N_max + 1) + b) 2 + q``.

    The count ``2 S R (N_max + 1)`` grows linearly with the sensors (1050 at the defaults
    S = R = 5, N = 20) and with the product of the levels.

    ``forward(index [*B]) -> (move [*B, 2], schedule [*B], offload [*B])``; :meth:`mask` gives
    the valid indices from the schedule mask.
    """

    def __init__(self, max_sensors: int, max_speed: float, max_turn: float,
                 speed_levels: int = 5, turn_levels: int = 5) -> None:  # fmt: skip
        super().__init__()
        check_number("speed_levels", speed_levels, 2, integer=True)
        check_number("turn_levels", turn_levels, 1, integer=True)
        self.pairs = 2 * (max_sensors + 1)
        turns = (
            torch.linspace(-max_turn, max_turn, turn_levels) if turn_levels > 1 else torch.zeros(1)
        )
        self.register_buffer("speeds", torch.linspace(0.0, max_speed, speed_levels))
        self.register_buffer("turns", turns)
        self.n = speed_levels * turn_levels * self.pairs

    def forward(self, index: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        pair, move = index % self.pairs, torch.div(index, self.pairs, rounding_mode="floor")
        levels = len(self.turns)
        speed = self.speeds[torch.div(move, levels, rounding_mode="floor")]
        turn = self.turns[move % levels]
        return torch.stack([speed, turn], -1), torch.div(pair, 2, rounding_mode="floor"), pair % 2

    def schedule_of(self) -> Tensor:
        """``[n]``: the schedule value of each flat index."""
        return self(torch.arange(self.n, device=self.speeds.device))[1]

    def mask(self, schedule_mask: Tensor) -> Tensor:
        """``[*B, N_max + 1]`` → ``[*B, n]``: the indices whose schedule exists."""
        reps = self.n // self.pairs
        return pair_mask(schedule_mask).repeat(*(1,) * (schedule_mask.dim() - 1), reps)


class RelaxedActionDecoder(nn.Module):
    """DDPG's relaxation: one vector in ``[-1, 1]^(2 + (N_max + 1) + 2)`` = (speed, turn) scaled
    by :func:`scale_move`, then one score per schedule value and one per offload value; the
    schedule is the argmax of the existing SNs' scores (padded SNs masked out), the offload the
    argmax of its two scores (ties: the lower value).

    ``forward(relaxed, schedule_mask) -> (move, schedule, offload)``.
    """

    def __init__(self, max_sensors: int, max_speed: float, max_turn: float) -> None:
        super().__init__()
        self.schedules, self.max_speed, self.max_turn = max_sensors + 1, max_speed, max_turn
        self.size = 2 + self.schedules + 2

    def schedule_of(self) -> Tensor:
        """``[size]``: the schedule value each entry scores (0 for the move and offload ones)."""
        out = torch.zeros(self.size, dtype=torch.long)
        out[2 : 2 + self.schedules] = torch.arange(self.schedules)
        return out

    def forward(self, relaxed: Tensor, schedule_mask: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        move = scale_move(relaxed[..., :2], self.max_speed, self.max_turn)
        scores = relaxed[..., 2 : 2 + self.schedules].masked_fill(~schedule_mask, -math.inf)
        return move, scores.argmax(-1), relaxed[..., -2:].argmax(-1)


class GumbelOneHot(nn.Module):
    """DDPG's discrete choices as one-hot vectors (``discrete: gumbel``), after MADDPG's
    discrete actors (Lowe et al. 2017): a hard one-hot sample of each group's Gumbel-softmax
    (Jang et al. 2017) whose gradient is the soft sample's (straight-through), so the critic
    scores ``(state, move, one-hot schedule, one-hot offload)``, the action the env gets, and the
    actor's gradient reaches the logits; padded SNs are masked out. Under
    ``ExplorationType.DETERMINISTIC`` (evaluation; :func:`~uav_torchrl.modules.networks.sampling`)
    each group is the one-hot of its argmax.

    ``forward(move [*B, 2], logits [*B, (N_max + 1) + 2], schedule_mask [*B, N_max + 1]) ->
    [*B, 2 + (N_max + 1) + 2]``, :class:`RelaxedActionDecoder`'s layout (its argmax decodes it).
    """

    def __init__(self, max_sensors: int, temperature: float = 1.0) -> None:
        super().__init__()
        check_number("temperature", temperature, 0.0, low_open=True, high_open=True)
        self.schedules, self.temperature = max_sensors + 1, temperature

    def forward(self, move: Tensor, logits: Tensor, schedule_mask: Tensor) -> Tensor:
        schedule = logits[..., : self.schedules].masked_fill(~schedule_mask, -math.inf)
        groups = [self._one_hot(schedule), self._one_hot(logits[..., self.schedules :])]
        return torch.cat([move, *groups], -1)

    def _one_hot(self, logits: Tensor) -> Tensor:
        if sampling():
            return F.gumbel_softmax(logits, tau=self.temperature, hard=True)
        return F.one_hot(logits.argmax(-1), logits.shape[-1]).to(logits.dtype)


class ParameterizedDecoder(nn.Module):
    """P-DQN's action: the chosen pair ``k = 2 b + q`` and the ``[*B, 2 K]`` parameters of every
    pair (``[-1, 1]``, scaled by :func:`scale_move`); the move is pair ``k``'s parameters.

    ``forward(index, parameters) -> (move, schedule, offload)``.
    """

    def __init__(self, max_speed: float, max_turn: float) -> None:
        super().__init__()
        self.max_speed, self.max_turn = max_speed, max_turn

    def forward(self, index: Tensor, parameters: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        per_pair = parameters.unflatten(-1, (-1, 2))
        chosen = per_pair.gather(-2, index[..., None, None].expand(*index.shape, 1, 2)).squeeze(-2)
        move = scale_move(chosen, self.max_speed, self.max_turn)
        return move, torch.div(index, 2, rounding_mode="floor"), index % 2


class ScaleToBounds(nn.Module):
    """A gymnasium ``Box`` action from a unit vector: ``[*B, n]`` in ``[-1, 1]`` → ``low + (u + 1)
    / 2 (high - low)`` ``[*B, *shape]`` (DDPG's actor and P-DQN's parameters on a gymnasium
    task)."""

    def __init__(self, low: Tensor, high: Tensor) -> None:
        super().__init__()
        self.shape = tuple(low.shape)
        self.register_buffer("low", low.reshape(-1).float(), persistent=False)
        self.register_buffer("high", high.reshape(-1).float(), persistent=False)

    def forward(self, unit: Tensor) -> Tensor:
        value = self.low + (unit + 1) * (0.5 * (self.high - self.low))
        return value.reshape(*value.shape[:-1], *self.shape)


class KindAndParameters(nn.Module):
    """P-DQN's action on a parameterised gymnasium task: the chosen kind ``[*B]`` as it is and
    every kind's parameters ``[*B, K P]`` in ``[-1, 1]`` scaled into the task's ``Box`` (the env
    reads the chosen kind's).

    ``forward(index, parameters) -> (kind, parameters)``.
    """

    def __init__(self, low: Tensor, high: Tensor) -> None:
        super().__init__()
        self.scale = ScaleToBounds(low, high)

    def forward(self, index: Tensor, parameters: Tensor) -> tuple[Tensor, Tensor]:
        return index, self.scale(parameters)


class ParameterNetwork(nn.Module):
    """P-DQN's ``x(s)``: ``[*B, obs]`` → ``[*B, K P]`` in ``[-1, 1]`` (tanh), the continuous
    parameters of every one of the ``K`` discrete actions (``P`` = 2: speed and turn)."""

    def __init__(self, observation_dim: int, actions: int, cells: Sequence[int],
                 activation: str = "relu", params_per_action: int = 2,
                 device: torch.device | str | None = None) -> None:  # fmt: skip
        super().__init__()
        self.net = make_mlp(observation_dim, cells, out_features=actions * params_per_action,
                            activation=activation, device=device)  # fmt: skip

    def forward(self, observation: Tensor) -> Tensor:
        return torch.tanh(self.net(observation))


class ParameterizedQNetwork(nn.Module):
    """P-DQN's ``Q(s, x_1..x_K)`` ``[*B, K]`` from ``[*B, obs]`` and ``[*B, K P]``: an MLP on
    their concatenation.

    With ``multi_pass`` (MP-DQN, Bester et al. 2019) ``Q_k`` is output ``k`` of a pass of the same
    MLP whose input holds only ``x_k`` (the other actions' parameters zeroed), so no ``Q_k``
    depends on another action's parameters. The ``K`` passes share the observation's part of the
    first layer and need only output ``k`` of pass ``k``: both are computed once (the same
    numbers as ``K`` full passes, :meth:`naive_multi_pass`, at about ``1 / 3`` of the cost).
    Without it (P-DQN, Xiong et al. 2018) one pass sees every parameter.
    """

    def __init__(self, observation_dim: int, actions: int, cells: Sequence[int],
                 activation: str = "relu", params_per_action: int = 2, multi_pass: bool = False,
                 device: torch.device | str | None = None) -> None:  # fmt: skip
        super().__init__()
        self.actions, self.params_per_action, self.multi_pass = (
            actions,
            params_per_action,
            multi_pass,
        )
        self.net = make_mlp(observation_dim + actions * params_per_action, cells,
                            out_features=actions, activation=activation, device=device)  # fmt: skip

    def forward(self, observation: Tensor, parameters: Tensor) -> Tensor:
        if not self.multi_pass:
            return self.net(torch.cat([observation, parameters], -1))
        layers = list(self.net)
        first, last = layers[0], layers[-1]
        d, k, p = observation.shape[-1], self.actions, self.params_per_action
        shared = F.linear(observation, first.weight[:, :d], first.bias)  # [*B, H]
        own = torch.einsum(
            "...kp,hkp->...kh",
            parameters.unflatten(-1, (k, p)),
            first.weight[:, d:].unflatten(-1, (k, p)),
        )  # pass k's x_k part
        h = shared.unsqueeze(-2) + own  # [*B, K passes, H]
        for layer in layers[1:-1]:
            h = layer(h)
        return torch.einsum("...kh,kh->...k", h, last.weight) + last.bias

    def naive_multi_pass(self, observation: Tensor, parameters: Tensor) -> Tensor:
        """MP-DQN as written: ``K`` full passes, pass ``k`` with every ``x_j`` but ``x_k``
        zeroed, output ``k`` of each."""
        k, p = self.actions, self.params_per_action
        eye = torch.eye(k, device=parameters.device)[:, :, None]
        per_pass = (parameters.unflatten(-1, (1, k, p)) * eye).flatten(-2)  # [*B, K, K P]
        obs = observation.unsqueeze(-2).expand(*observation.shape[:-1], k, observation.shape[-1])
        return self.net(torch.cat([obs, per_pass], -1)).diagonal(dim1=-2, dim2=-1)
