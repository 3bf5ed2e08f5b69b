"""One slot of the UAV model (SPEC 1.3-1.5) as pure tensor functions.

:func:`advance` maps a state, an action and the slot's random numbers to the next state and the
reward; :func:`observe` maps a state to the policy's observation. Neither reads or writes anything
but its arguments, and every tensor they return is new, so a rollout may keep what a step
returned. They are the reference (and the CUDA path); ``UAVDataCollectionEnv(kernel="cpp")``
runs the same slot as one fused C++ loop (:mod:`uav_torchrl.envs.slot_kernel`), tested against
them.

Per-sensor state is float ``[B, N_max]`` (flags as 0/1); per-UAV state is ``[B, 1]`` (position
``[B, 2]``); the scalars are 0-dim tensors (a Python number in an eager tensor op costs a
conversion about as dear as the op at these sizes).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from uav_torchrl.envs import physics
from uav_torchrl.envs.config import UAVEnvConfig

State = dict[str, Tensor]

# Columns of the slot's float uniforms: LoS of (uplink, DC link), fading of both, harvest.
_LOS, _FADE, _HARVEST = slice(0, 2), slice(2, 4), slice(4, 5)


def constants(cfg: UAVEnvConfig, device: torch.device) -> dict[str, Tensor]:
    """The slot's scalars of ``cfg`` as 0-dim tensors on ``device``."""

    def f(value: float) -> Tensor:
        return torch.tensor(value, dtype=torch.float32, device=device)

    return {
        "one": f(1.0), "one_i": torch.tensor(1, device=device),
        "link_power": torch.tensor([cfg.sensor_tx_power, cfg.tx_power], device=device),
        "uplink_threshold": f(physics.db_to_linear(cfg.snr_threshold_db)),
        "tx_scheduled": f(cfg.slot_duration - cfg.schedule_duration),
        "tx_alone": f(cfg.slot_duration), "tx_power": f(cfg.tx_power),
        "packet_bits": f(cfg.packet_bits),
        "solar_air": f(physics.solar_energy(cfg.altitude, cfg)),
        "solar_ground": f(physics.solar_energy(0.0, cfg)),
        "energy_low": f(cfg.energy_low), "energy_resume": f(cfg.energy_resume),
        "battery": f(cfg.battery_capacity), "area": f(cfg.area_size), "zero": f(0.0),
        "max_speed": f(cfg.max_speed), "max_turn": f(cfg.max_turn),
        "two_pi": f(2 * math.pi), "half_slot": f(0.5 * cfg.slot_duration),
        "inv_slot": f(1.0 / cfg.slot_duration), "slot": f(cfg.slot_duration),
        "aoi_weight": f(cfg.aoi_weight), "energy_weight": f(cfg.energy_weight),
        "reward_scale": f(-1.0 / cfg.horizon), "inv_horizon": f(1.0 / cfg.horizon),
        "inv_speed": f(1.0 / cfg.max_speed), "inv_capacity": f(1.0 / cfg.battery_capacity),
    }  # fmt: skip


def advance(
    c: dict[str, Tensor], phy: physics.Physics, task: dict[str, Tensor], s: State,
    move: Tensor, schedule: Tensor, offload: Tensor, arrivals: Tensor, uniforms: Tensor,
) -> tuple[State, Tensor]:  # fmt: skip
    """The state after one slot and its reward ``[B, 1]`` (SPEC 1.3, 1.4).

    Args:
        c: :func:`constants`.
        phy: the config's physics.
        task: per-env task tensors: ``arrival_threshold`` int32 ``[B, N]`` (an SN samples when
            its 16-bit draw is below it), ``solar_prob`` ``[B, 1]``, ``mask`` float ``[B, N]``
            and ``node_x``, ``node_y`` ``[B, N + 1]`` (the DC is node 0).
        s: the state (see ``UAVDataCollectionEnv``).
        move: float ``[B, 2]`` (speed, turn); schedule, offload: int64 ``[B, 1]``, in range.
        arrivals: int16 ``[B, N]`` uniform integers; uniforms: ``[B, 5]`` in (0, 1).
    """
    working = s["mode"].bool()  # [B, 1]
    scheduled = schedule.bool()

    # 1. arrivals (a new packet replaces the old one) and ageing, in both modes
    arrive = (arrivals < task["arrival_threshold"]).float()
    sn_age = (s["sn_age"] + s["sn_has"]) * (c["one"] - arrive)
    sn_has = torch.maximum(s["sn_has"], arrive)
    uav_age = s["uav_age"] + s["uav_has"]

    # 2. upload of the scheduled SN: U = Y + 1 and the packet moves to the UAV
    heard, dc_rate = _links(c, phy, task, s["position"], schedule, uniforms)
    target = (schedule - c["one_i"]).clamp(min=0)
    target_has = sn_has.gather(1, target)
    received = (heard & scheduled & working).float() * target_has
    new_age = torch.lerp(uav_age.gather(1, target), sn_age.gather(1, target) + c["one"], received)
    uav_age = uav_age.scatter(1, target, new_age)
    held = s["uav_has"]
    uav_has = held.scatter(1, target, torch.maximum(held.gather(1, target), received))
    sn_has = sn_has.scatter(1, target, target_has - received)

    # 3. offload of the whole buffer: delivered SNs take AoI = U, the others grow by one
    offloading = offload.bool() & working
    tx_time = torch.where(scheduled, c["tx_scheduled"], c["tx_alone"])
    load = uav_has.sum(-1, keepdim=True) * c["packet_bits"]
    delivered = (offloading & (load <= dc_rate * tx_time)).float()
    aoi = s["aoi"] + task["mask"]
    aoi = torch.addcmul(aoi, uav_age - aoi, uav_has * delivered)
    kept = c["one"] - delivered
    uav_has, uav_age = uav_has * kept, uav_age * kept

    # 4-5. flight, energy and mode
    fly = _fly(c, phy, s, move, working)
    e_c = torch.addcmul(fly["propulsion"], offloading * tx_time, c["tx_power"]) * working
    harvest = torch.where(working, c["solar_air"], c["solar_ground"])
    harvest = harvest * (uniforms[:, _HARVEST] < task["solar_prob"])
    energy = torch.minimum(s["energy"] + harvest - e_c, c["battery"])
    mode = (energy >= torch.where(working, c["energy_low"], c["energy_resume"])).float()

    # 6. reward: -(w1 sum_n delta + w2 e_c) / T
    reward = torch.addcmul(aoi.sum(-1, keepdim=True) * c["aoi_weight"], e_c, c["energy_weight"])
    state = {
        "position": fly["position"], "speed": fly["speed"] * mode, "heading": fly["heading"],
        "direction": fly["direction"], "energy": energy, "mode": mode,
        "t": s["t"] + c["one_i"], "sn_has": sn_has, "sn_age": sn_age, "uav_has": uav_has,
        "uav_age": uav_age, "aoi": aoi, "e_c": e_c, "restoring": ~working,
        "sn_has_packet": sn_has.bool(), "uav_has_packet": uav_has.bool(),
    }  # fmt: skip
    return state, reward * c["reward_scale"]


def _links(
    c: dict[str, Tensor], phy: physics.Physics, task: dict[str, Tensor], position: Tensor,
    schedule: Tensor, uniforms: Tensor,
) -> tuple[Tensor, Tensor]:  # fmt: skip
    """This slot's channels of the uplink from the scheduled node and of the DC link, both at
    the start-of-slot position: whether the uplink SNR reaches ``xi_th`` (``[B, 1]``) and the DC
    rate ``R_u`` in bit/s (``[B, 1]``)."""
    nodes = torch.cat([schedule, torch.zeros_like(schedule)], dim=-1)  # DC is node 0
    dx = task["node_x"].gather(1, nodes) - position[:, :1]
    dy = task["node_y"].gather(1, nodes) - position[:, 1:]
    dist = torch.addcmul(dx * dx, dy, dy).sqrt()  # [B, 2]: uplink, DC link
    los = uniforms[:, _LOS] < phy.los_probability(dist)
    fading = -torch.log1p(-uniforms[:, _FADE])  # |h~|^2 ~ Exp(1)
    snr = phy.snr(phy.large_scale_gain(dist, los), fading, c["link_power"])
    return snr[:, :1] >= c["uplink_threshold"], phy.rate(snr[:, 1:])


def _fly(
    c: dict[str, Tensor], phy: physics.Physics, s: State, move: Tensor, working: Tensor
) -> State:
    """Flight of the slot (working mode only), with the applied, clipped values:
    ``eq:update_rela_loc`` then clipping to the area; propulsion energy at the start speed."""
    speed = s["speed"]
    new_speed = torch.clamp(move[:, :1], c["zero"], c["max_speed"]) * working
    turn = torch.clamp(move[:, 1:], -c["max_turn"], c["max_turn"]) * working
    heading = torch.remainder(s["heading"] + turn, c["two_pi"])
    direction = torch.cat([torch.cos(heading), torch.sin(heading)], dim=-1)
    step_len = (speed + new_speed) * c["half_slot"]
    position = torch.clamp(torch.addcmul(s["position"], step_len, direction), c["zero"], c["area"])
    accel = (new_speed - speed) * c["inv_slot"]
    propulsion = phy.propulsion_power(speed, accel) * c["slot"]
    return {"position": position, "speed": new_speed, "heading": heading,
            "direction": direction, "propulsion": propulsion}  # fmt: skip


def observe(c: dict[str, Tensor], task: dict[str, Tensor], s: State) -> Tensor:
    """The policy input of SPEC 1.5 ``[B, 7 N + 8]``, the relative positions as ``[dx_0 ..
    dx_N, dy_0 .. dy_N]`` (DC first; ``task`` has ``node_offset`` and ``node_scale`` ``[B, 2 N +
    2]``, zero for padded SNs), features assembled by one concatenation."""
    n = s["aoi"].shape[-1]
    inv_t = c["inv_horizon"]
    rel = torch.addcmul(
        task["node_offset"], s["position"].repeat_interleave(n + 1, dim=1), task["node_scale"]
    )
    return torch.cat(
        [
            rel, s["speed"] * c["inv_speed"], s["direction"], s["sn_age"] * inv_t, s["sn_has"],
            s["uav_age"] * inv_t, s["uav_has"], s["aoi"] * inv_t, s["energy"] * c["inv_capacity"],
            s["mode"], s["t"] * inv_t,
        ],
        dim=-1,
    )  # fmt: skip


def step(
    c: dict[str, Tensor], phy: physics.Physics, task: dict[str, Tensor], s: State,
    move: Tensor, schedule: Tensor, offload: Tensor, arrivals: Tensor, uniforms: Tensor,
) -> tuple[State, Tensor, Tensor]:  # fmt: skip
    """:func:`advance` then :func:`observe`: the next state, the reward and the observation."""
    state, reward = advance(c, phy, task, s, move, schedule, offload, arrivals, uniforms)
    return state, reward, observe(c, task, state)


def observation_layout(n: int) -> dict[str, slice]:
    """Where each feature of :func:`observe`'s vector lies, for ``N_max = n``: ``"dx"`` and
    ``"dy"`` (``n + 1`` each, the DC first), ``"speed"``, ``"cos"``, ``"sin"``, the per-sensor
    ``"sn_age"``, ``"sn_has"``, ``"uav_age"``, ``"uav_has"``, ``"aoi"`` (``n`` each),
    ``"energy"``, ``"mode"``, ``"t"``."""
    sizes = (
        ("dx", n + 1), ("dy", n + 1), ("speed", 1), ("cos", 1), ("sin", 1), ("sn_age", n),
        ("sn_has", n), ("uav_age", n), ("uav_has", n), ("aoi", n), ("energy", 1), ("mode", 1),
        ("t", 1),
    )  # fmt: skip
    layout, start = {}, 0
    for name, size in sizes:
        layout[name] = slice(start, start + size)
        start += size
    return layout
