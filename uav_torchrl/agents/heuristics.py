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
from uav_torchrl.errors import check_bool, check_number, config_scope
from uav_torchrl.training.evaluation import evaluate_episodes

_ACTION_KEYS = [K.MOVE, K.SCHEDULE, K.OFFLOAD]


class GreedyAoI(nn.Module):
    """The AoI-based baseline (paper V-A, SPEC 4).

    Target: among the SNs that hold a packet, the one with the largest AoI at the DC (lowest index
    on ties); when none holds one, the SN with the largest AoI, flown to but not scheduled. The UAV
    turns toward the target as fast as ``max_turn`` allows and flies at ``speed`` (the paper's:
    full speed), slowing only so as not to overshoot it within one slot, unless ``cruise``: then
    it keeps flying at ``speed`` and circles the target instead of hovering over it (propulsion
    power is lowest near 10-12 m/s, and hovering costs more than cruising: SPEC 2). It schedules
    the target whenever the target holds a packet and offloads whenever its buffer holds one or
    it schedules (the upload comes first in the slot), so a packet is forwarded as soon as it is
    collected.

    Args:
        cfg: the env's config.
        speed: the flight speed (m/s) in ``(0, max_speed]``; None: ``max_speed``.
        cruise: never slow down below ``speed`` (no hovering).
    """

    def __init__(self, cfg: UAVEnvConfig, speed: float | None = None, cruise: bool = False) -> None:
        super().__init__()
        speed = cfg.max_speed if speed is None else speed
        check_number("speed", speed, 0.0, cfg.max_speed, low_open=True)
        check_bool("cruise", cruise)
        self.cfg, self.speed, self.cruise = cfg, float(speed), cruise

    def forward(
        self,
        position: Tensor,
        speed: Tensor,
        heading: Tensor,
        aoi: Tensor,
        sn_has: Tensor,
        uav_has: Tensor,
        sensors: Tensor,
        mask: Tensor,
    ) -> tuple[Tensor, Tensor, Tensor]:
        cfg = self.cfg
        holding = sn_has & mask
        any_holding = holding.any(-1)
        score = torch.where(holding | (mask & ~any_holding[..., None]), aoi, -math.inf)
        target = score.argmax(-1)  # first maximum on ties
        goal = torch.gather(sensors, -2, target[..., None, None].expand(*target.shape, 1, 2))
        offset = goal.squeeze(-2) - position
        dist = torch.linalg.vector_norm(offset, dim=-1, keepdim=True)
        bearing = torch.atan2(offset[..., 1:], offset[..., :1])
        turn = torch.remainder(bearing - heading + math.pi, 2 * math.pi) - math.pi
        turn = turn.clamp(-cfg.max_turn, cfg.max_turn)
        if self.cruise:
            new_speed = torch.full_like(dist, self.speed)
        else:  # average speed over the slot is (v + v1) / 2: reach the target without passing it
            new_speed = (2 * dist / cfg.slot_duration - speed).clamp(0.0, self.speed)
        schedule = torch.where(any_holding, target + 1, 0)
        offload = (uav_has.any(-1) | (schedule > 0)).long()
        return torch.cat([new_speed, turn], -1), schedule, offload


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


def greedy_policy(env, speed: float | None = None, cruise: bool = False) -> TensorDictModule:
    """The AoI-based heuristic of ``env``'s config (``policy=greedy``; ``policy.speed`` and
    ``policy.cruise``: :class:`GreedyAoI`)."""
    in_keys = [
        K.POSITION,
        K.SPEED,
        K.HEADING,
        K.AOI,
        K.SN_HAS_PACKET,
        K.UAV_HAS_PACKET,
        K.SENSORS,
        K.SENSOR_MASK,
    ]
    with config_scope("policy"):
        greedy = GreedyAoI(env.config, speed, cruise)
    return TensorDictModule(greedy, in_keys=in_keys, out_keys=_ACTION_KEYS)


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


# The heuristics of :func:`evaluate_baselines` as results tables name them.
BASELINE_NAMES = {
    "greedy": "AoI heuristic (paper: full speed)",
    "greedy_tuned": "AoI heuristic at its best speed",
    "random": "random",
}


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


def evaluate_baselines(env, seed: int, episodes: int) -> dict[str, dict[str, Tensor]]:
    """Each metric per episode ``[episodes]`` of the paper's AoI heuristic (``greedy``: full
    speed), the AoI heuristic at its best speed (``greedy_tuned``: cruising at the speed
    :func:`tune_greedy_speed` picks on other episodes; its ``speed`` is a metric too) and
    random, ``env`` reseeded with ``seed`` before each so that all play the episodes a policy
    evaluated after ``env.set_seed(seed)`` played."""
    speed = tune_greedy_speed(env, seed, episodes)
    policies = {
        "greedy": greedy_policy(env),
        "greedy_tuned": greedy_policy(env, speed, cruise=True),
        "random": random_policy(env),
    }
    out = {}
    for label, policy in policies.items():
        env.set_seed(seed)
        out[label] = evaluate_episodes(env, policy, episodes, env.max_episode_steps)
    out["greedy_tuned"]["speed"] = torch.full((episodes,), speed)
    return out
