"""Hand-written policies of the UAV task as TensorDict modules (work with ``env.rollout`` and
TorchRL collectors): the paper's AoI-based heuristic, uniform random and hover-idle.

Each factory takes the env (for its config and specs) and returns a ``TensorDictModule`` writing
``("action", "move")``, ``("action", "schedule")`` and ``("action", "offload")``.
"""

from __future__ import annotations

import math

import torch
from tensordict.nn import TensorDictModule
from torch import Tensor, nn

from uav_torchrl.envs import keys as K
from uav_torchrl.envs.config import UAVEnvConfig
from uav_torchrl.envs.physics import Physics, db_to_linear
from uav_torchrl.errors import check_bool, check_choice, check_number, config_scope
from uav_torchrl.training.evaluation import evaluate_episodes

_ACTION_KEYS = [K.MOVE, K.SCHEDULE, K.OFFLOAD]


def target_scores(aoi: Tensor, sn_has: Tensor, mask: Tensor) -> Tensor:
    """The AoI heuristic's preference over the SNs ``[..., N]``: the AoI of each SN that holds a
    packet, ``-inf`` elsewhere; when none holds one, the AoI of every existing SN (padded SNs
    ``-inf``). Its argmax (first maximum on ties) is the heuristic's target."""
    holding = sn_has & mask
    any_holding = holding.any(-1, keepdim=True)
    return torch.where(holding | (mask & ~any_holding), aoi, -math.inf)


def steer(cfg: UAVEnvConfig, position: Tensor, speed: Tensor, heading: Tensor, goal: Tensor,
          cruise_speed: Tensor | float, cruise: bool) -> Tensor:  # fmt: skip
    """The move ``[..., 2]`` (speed, turn) toward ``goal`` ``[..., 2]``: turn toward it as fast as
    ``max_turn`` allows and fly at ``cruise_speed`` (a float or ``[..., 1]``), slowing only so as
    not to pass it within the slot unless ``cruise`` (then circle it)."""
    offset = goal - position
    dist = torch.linalg.vector_norm(offset, dim=-1, keepdim=True)
    bearing = torch.atan2(offset[..., 1:], offset[..., :1])
    turn = torch.remainder(bearing - heading + math.pi, 2 * math.pi) - math.pi
    turn = turn.clamp(-cfg.max_turn, cfg.max_turn)
    cruise_speed = torch.as_tensor(cruise_speed, dtype=dist.dtype, device=dist.device)
    if cruise:
        new_speed = cruise_speed.expand_as(dist)
    else:  # average speed over the slot is (v + v1) / 2: reach the target without passing it
        new_speed = torch.minimum((2 * dist / cfg.slot_duration - speed).clamp(min=0.0),
                                  cruise_speed)  # fmt: skip
    return torch.cat([new_speed, turn], -1)


class UplinkGain(nn.Module):
    """The AoI an upload of each SN would take off the DC's AoI sum, in expectation over this
    slot's uplink and DC link (SPEC 1.3): ``p_up(d_n) p_dc (delta_n + 1 - (Y_n + 2))`` for an SN
    holding a packet (after the slot's ageing the UAV takes it at age ``Y + 2`` and delivers it,
    against ``delta + 1`` otherwise), against ``U_n + 1`` instead of ``delta_n + 1`` when the
    UAV already holds one of its packets; ``p_up`` is the closed-form success probability at the
    UAV's horizontal distance, ``p_dc`` that of the DC link. ``-inf`` for SNs without a packet
    or padded; ``[..., N]``."""

    def __init__(self, cfg: UAVEnvConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.physics = Physics(cfg)
        self.threshold = db_to_linear(cfg.snr_threshold_db)

    def forward(self, position: Tensor, aoi: Tensor, sn_age: Tensor, sn_has: Tensor,
                uav_age: Tensor, uav_has: Tensor, sensors: Tensor, mask: Tensor,
                dc: Tensor) -> Tensor:  # fmt: skip
        cfg, phy = self.cfg, self.physics
        dist = torch.linalg.vector_norm(sensors - position[..., None, :], dim=-1)
        p_up = phy.success_probability(dist, self.threshold, cfg.sensor_tx_power)
        dc_dist = torch.linalg.vector_norm(dc - position, dim=-1, keepdim=True)
        p_dc = phy.success_probability(dc_dist, self.threshold, cfg.tx_power)
        without = torch.where(uav_has, uav_age, aoi) + 1.0
        gain = p_up * p_dc * (without - (sn_age + 2.0))
        return torch.where(sn_has & mask, gain, -math.inf)


class GreedyAoI(nn.Module):
    """The AoI-based baseline (paper V-A, SPEC 4).

    Target: :func:`target_scores`' argmax, the SN with the largest AoI at the DC among those that
    hold a packet (lowest index on ties); when none holds one, the SN with the largest AoI, flown
    to but not scheduled. The UAV flies toward the target (:func:`steer`) at ``speed`` (the
    paper's: full speed), slowing only so as not to overshoot it within one slot, unless
    ``cruise``: then it keeps flying at ``speed`` and circles the target instead of hovering
    over it (propulsion power is lowest near 10-12 m/s, and hovering costs more than cruising:
    SPEC 2). It schedules the target whenever the target holds a packet (``schedule="target"``,
    the paper's) or the SN whose upload gains the most AoI in expectation
    (``schedule="gain"``, :class:`UplinkGain`: a nearby packet is taken on the way rather than
    a far one tried over a weak link), and offloads whenever its buffer holds one or it
    schedules (the upload comes first in the slot), so a packet is forwarded as soon as it is
    collected.

    Args:
        cfg: the env's config.
        speed: the flight speed (m/s) in ``(0, max_speed]``; None: ``max_speed``.
        cruise: never slow down below ``speed`` (no hovering).
        schedule: ``"target"`` or ``"gain"``.
    """

    def __init__(self, cfg: UAVEnvConfig, speed: float | None = None, cruise: bool = False,
                 schedule: str = "target") -> None:  # fmt: skip
        super().__init__()
        speed = cfg.max_speed if speed is None else speed
        check_number("speed", speed, 0.0, cfg.max_speed, low_open=True)
        check_bool("cruise", cruise)
        check_choice("schedule", schedule, ("target", "gain"))
        self.cfg, self.speed, self.cruise, self.schedule = cfg, float(speed), cruise, schedule
        self.gain = UplinkGain(cfg) if schedule == "gain" else None
        self.register_buffer("dc", torch.tensor(cfg.dc_position), persistent=False)

    def forward(
        self,
        position: Tensor,
        speed: Tensor,
        heading: Tensor,
        aoi: Tensor,
        sn_age: Tensor,
        sn_has: Tensor,
        uav_age: Tensor,
        uav_has: Tensor,
        sensors: Tensor,
        mask: Tensor,
    ) -> tuple[Tensor, Tensor, Tensor]:
        any_holding = (sn_has & mask).any(-1)
        target = target_scores(aoi, sn_has, mask).argmax(-1)  # first maximum on ties
        goal = torch.gather(sensors, -2, target[..., None, None].expand(*target.shape, 1, 2))
        move = steer(self.cfg, position, speed, heading, goal.squeeze(-2), self.speed,
                     self.cruise)  # fmt: skip
        if self.gain is None:
            pick = target
        else:
            gains = self.gain(position, aoi, sn_age, sn_has, uav_age, uav_has, sensors, mask,
                              self.dc.to(position.device))  # fmt: skip
            pick = gains.argmax(-1)
        schedule = torch.where(any_holding, pick + 1, 0)
        offload = (uav_has.any(-1) | (schedule > 0)).long()
        return move, schedule, offload


class UniformRandom(nn.Module):
    """Uniform actions: move uniform in its box, schedule uniform over ``{0} + existing SNs``,
    offload uniform. Draws from its own generator, so a seeded policy is reproducible."""

    def __init__(self, cfg: UAVEnvConfig, seed: int = 0) -> None:
        super().__init__()
        self.cfg = cfg
        self.generator = torch.Generator().manual_seed(seed)

    def forward(self, schedule_mask: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        cfg, gen, batch = self.cfg, self.generator, schedule_mask.shape[:-1]
        u = torch.rand(*batch, 2, generator=gen).to(schedule_mask.device)
        move = torch.stack([u[..., 0] * cfg.max_speed, (2 * u[..., 1] - 1) * cfg.max_turn], -1)
        weights = schedule_mask.float().reshape(-1, schedule_mask.shape[-1]).cpu()
        schedule = torch.multinomial(weights, 1, generator=gen).reshape(batch)
        offload = torch.randint(0, 2, batch, generator=gen)
        return move, schedule.to(schedule_mask.device), offload.to(schedule_mask.device)


class HoverIdle(nn.Module):
    """Hovers at the DC doing nothing: speed 0, no turn, no schedule, no offload."""

    def forward(self, schedule_mask: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        batch, dev = schedule_mask.shape[:-1], schedule_mask.device
        zeros = torch.zeros(batch, dtype=torch.long, device=dev)
        return torch.zeros(*batch, 2, device=dev), zeros, zeros.clone()


# What GreedyAoI reads, in its forward's order.
GREEDY_IN_KEYS = [K.POSITION, K.SPEED, K.HEADING, K.AOI, K.SN_AGE, K.SN_HAS_PACKET, K.UAV_AGE,
                  K.UAV_HAS_PACKET, K.SENSORS, K.SENSOR_MASK]  # fmt: skip


def greedy_policy(env, speed: float | None = None, cruise: bool = False,
                  schedule: str = "target") -> TensorDictModule:  # fmt: skip
    """The AoI-based heuristic of ``env``'s config (``policy=greedy``; ``policy.speed``,
    ``policy.cruise`` and ``policy.schedule``: :class:`GreedyAoI`)."""
    with config_scope("policy"):
        return greedy_module(env, speed, cruise, schedule)


def greedy_module(env, speed: float | None = None, cruise: bool = False,
                  schedule: str = "target") -> TensorDictModule:  # fmt: skip
    """:func:`greedy_policy` without its ``policy.`` prefix on bad options (for callers that
    name their own field)."""
    greedy = GreedyAoI(env.config, speed, cruise, schedule)
    return TensorDictModule(greedy.to(env.device), in_keys=GREEDY_IN_KEYS, out_keys=_ACTION_KEYS)


def random_policy(env, seed: int = 0) -> TensorDictModule:
    """Uniform random actions (``policy=random``)."""
    return TensorDictModule(
        UniformRandom(env.config, seed), in_keys=[K.SCHEDULE_MASK], out_keys=_ACTION_KEYS
    )


def idle_policy(env) -> TensorDictModule:
    """Hover-idle (``policy=idle``)."""
    return TensorDictModule(HoverIdle(), in_keys=[K.SCHEDULE_MASK], out_keys=_ACTION_KEYS)


# The flight speeds (m/s) the tuned heuristic picks from, and the offset of its tuning episodes'
# seed from the evaluation seed (the speed is chosen on other episodes than it is scored on).
SPEED_GRID = (4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0, 18.0, 20.0)
TUNING_SEED_OFFSET = 7919


def tune_greedy_speed(env, seed: int, episodes: int,
                      speeds: tuple[float, ...] = SPEED_GRID) -> float:  # fmt: skip
    """The speed of ``speeds`` (capped at the env's ``max_speed``) at which the cruising AoI
    heuristic (``cruise=True``) has the lowest mean cost on ``episodes`` episodes of ``env``
    seeded with ``seed + TUNING_SEED_OFFSET``."""
    costs = {}
    for v in sorted({min(s, env.config.max_speed) for s in speeds}):
        env.set_seed(seed + TUNING_SEED_OFFSET)
        played = evaluate_episodes(env, greedy_policy(env, v, cruise=True), episodes,
                                   env.max_episode_steps)  # fmt: skip
        costs[v] = played["cost"].mean().item()
    return min(costs, key=costs.get)
