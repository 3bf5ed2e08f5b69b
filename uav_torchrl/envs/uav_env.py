"""The batched solar-powered UAV data-collection environment (SPEC section 1).

One ``step`` is one slot for each of the ``B`` batch elements, each with a task of its own (sensor
layout padded to ``N_max``). All randomness comes from one ``torch.Generator`` on the env's device,
so the same seed and the same actions give the same rollout.

Performance: per-sensor state is held as contiguous float ``[B, N_max]`` tensors (flags as 0/1,
published as bool), each slot makes new tensors and never writes old ones, so rollouts may keep
what a step returned. The channel is sampled only for the scheduled SN and the DC link, and
arrivals compare 16-bit uniform integers with a per-sensor threshold.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from types import SimpleNamespace

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from uav_torchrl.envs import keys as K
from uav_torchrl.envs import physics
from uav_torchrl.envs.config import UAVEnvConfig
from uav_torchrl.envs.tasks import Task, check_tasks, default_task

# Columns of the per-slot float uniforms: LoS of (uplink, DC link), fading of both, harvest.
_LOS, _FADE, _HARVEST = slice(0, 2), slice(2, 4), slice(4, 5)


class UAVDataCollectionEnv(EnvBase):
    """Batched TorchRL env of a solar-powered UAV collecting status updates (SPEC section 1).

    Args:
        config: the physical and task parameters; ``UAVEnvConfig()`` (paper Table I) by default.
        batch_size: ``[B]``, the number of independent copies (one task each).
        seed: seed of the env's generator; drawn from torch's global RNG when None.
        device: where state and computation live (CPU or CUDA).

    Keys: the action is ``("action", "move")`` float ``[B, 2]`` (speed, turn), ``("action",
    "schedule")`` int64 ``[B]`` in ``{0..N_max}`` and ``("action", "offload")`` int64 ``[B]`` in
    ``{0, 1}``; observations are ``"observation"`` ``[B, 7 N_max + 8]``, ``"schedule_mask"`` bool
    ``[B, N_max + 1]`` and the raw ``("state", ...)`` and ``("info", ...)`` entries of SPEC 1.5.
    """

    batch_locked = True

    def __init__(
        self,
        config: UAVEnvConfig | None = None,
        *,
        batch_size: Sequence[int] | int = (1,),
        seed: int | None = None,
        device: torch.device | str | None = None,
    ) -> None:
        batch_size = torch.Size([batch_size] if isinstance(batch_size, int) else batch_size)
        if len(batch_size) != 1 or batch_size[0] < 1:
            raise ValueError(f"batch_size={list(batch_size)} must be [B] with B >= 1")
        super().__init__(device=device or "cpu", batch_size=batch_size)
        self.config = cfg = config or UAVEnvConfig()
        self._make_specs()
        dev, b = self.device, self.num_envs
        self._generator = torch.Generator(device=dev)
        # Random bits of a slot: int16 words for the arrivals, then 3 int64 words for 5 uniforms.
        self._arrival_words = (cfg.n_max + 3) // 4
        self._bits = torch.empty(b, self._arrival_words + 3, dtype=torch.int64, device=dev)
        self._dc = torch.tensor(cfg.dc_position, device=dev)
        self._physics = physics.Physics(cfg, dev)
        # Scratch space for the step's temporaries, reused every slot (never returned to callers,
        # so it stays warm in cache; what a step returns is always freshly allocated).
        n = cfg.n_max
        self._scratch = SimpleNamespace(
            hit=torch.empty(b, n, dtype=torch.bool, device=dev),
            a=torch.empty(b, n, device=dev), b=torch.empty(b, n, device=dev),
            c=torch.empty(b, n, device=dev), node=torch.empty(b, 2 * n + 2, device=dev),
        )  # fmt: skip
        self._c = self._constants()
        self._next_tasks = default_task(cfg).expand(b).clone().to(dev)
        self._apply_tasks(torch.ones(b, dtype=torch.bool, device=dev))
        self._state: dict[str, Tensor] | None = None
        if seed is None:
            seed = int(torch.empty((), dtype=torch.int64).random_().item())
        self.set_seed(seed)

    def _constants(self) -> SimpleNamespace:
        """The step's scalars as 0-dim tensors: a Python number in a tensor op costs a conversion,
        about as much as the op itself at these sizes."""
        cfg, dev = self.config, self.device

        def f(value: float) -> Tensor:
            return torch.tensor(value, dtype=torch.float32, device=dev)

        def i(value: int) -> Tensor:
            return torch.tensor(value, dtype=torch.int64, device=dev)

        return SimpleNamespace(
            zero_i=i(0), one_i=i(1), n_max_i=i(cfg.n_max), horizon_i=i(cfg.horizon), one=f(1.0),
            link_power=torch.tensor([cfg.sensor_tx_power, cfg.tx_power], device=dev),
            uplink_threshold=f(physics.db_to_linear(cfg.snr_threshold_db)),
            tx_scheduled=f(cfg.slot_duration - cfg.schedule_duration),
            tx_alone=f(cfg.slot_duration),
            tx_power=f(cfg.tx_power), packet_bits=f(cfg.packet_bits),
            solar_air=f(physics.solar_energy(cfg.altitude, cfg)),
            solar_ground=f(physics.solar_energy(0.0, cfg)),
            energy_low=f(cfg.energy_low), energy_resume=f(cfg.energy_resume),
            two_pi=f(2 * math.pi), half_slot=f(0.5 * cfg.slot_duration),
            inv_slot=f(1.0 / cfg.slot_duration), slot=f(cfg.slot_duration),
            aoi_weight=f(cfg.aoi_weight), energy_weight=f(cfg.energy_weight),
            reward_scale=f(-1.0 / cfg.horizon), inv_horizon=f(1.0 / cfg.horizon),
            inv_speed=f(1.0 / cfg.max_speed), inv_capacity=f(1.0 / cfg.battery_capacity),
            u_shift=f(2.0**23 + 0.5), u_scale=f(2.0**-24),
        )  # fmt: skip

    @property
    def num_envs(self) -> int:
        """``B``."""
        return self.batch_size[0]

    @property
    def max_episode_steps(self) -> int:
        """Episode length ``T`` (every episode lasts exactly ``T`` slots)."""
        return self.config.horizon

    @property
    def tasks(self) -> Task:
        """The tasks in play, a :class:`Task` of batch size ``[B]``."""
        return self._tasks

    # -- specs ------------------------------------------------------------------------------------
    def _make_specs(self) -> None:
        cfg, n = self.config, self.config.n_max

        def boolean(*shape: int) -> Categorical:
            return Categorical(2, shape=shape, dtype=torch.bool)

        def real(*shape: int, dtype: torch.dtype = torch.float32) -> Unbounded:
            return Unbounded(shape=shape, dtype=dtype)

        state = Composite(
            position=real(2), speed=real(1), heading=real(1), energy=real(1), mode=real(1),
            aoi=real(n), sn_age=real(n), sn_has_packet=boolean(n), uav_age=real(n),
            uav_has_packet=boolean(n), sensors=real(n, 2), sensor_mask=boolean(n),
            t=real(1, dtype=torch.int64),
        )  # fmt: skip
        self.full_observation_spec_unbatched = Composite(
            observation=real(cfg.observation_dim),
            schedule_mask=boolean(n + 1),
            state=state,
            info=Composite(energy=real(1), restoring=boolean(1)),
        )
        move = Bounded(
            low=torch.tensor([0.0, -cfg.max_turn]),
            high=torch.tensor([cfg.max_speed, cfg.max_turn]),
            shape=(2,),
        )
        self.full_action_spec_unbatched = Composite(
            action=Composite(move=move, schedule=Categorical(n + 1), offload=Categorical(2))
        )
        self.full_reward_spec_unbatched = Composite(reward=real(1))
        self.full_done_spec_unbatched = Composite(
            done=boolean(1), terminated=boolean(1), truncated=boolean(1)
        )

    # -- tasks ------------------------------------------------------------------------------------
    def set_tasks(self, tasks: Task, env_ids: Tensor | Sequence[int] | None = None) -> None:
        """Sets the tasks of ``env_ids`` (all envs when None); each takes effect at its next reset.

        Args:
            tasks: a :class:`Task` batch with one row per env id (``[B]`` when ``env_ids`` is None).
            env_ids: indices of the envs to change.
        """
        ids = self._env_ids() if env_ids is None else torch.as_tensor(env_ids, device=self.device)
        tasks = tasks.to(self.device)
        check_tasks(tasks, self.config, len(ids))
        pending = self._next_tasks.clone()
        pending[ids] = tasks
        pending.positions = pending.positions * pending.mask[..., None]
        self._next_tasks = pending

    def _env_ids(self) -> Tensor:
        return torch.arange(self.num_envs, device=self.device)

    def _apply_tasks(self, which: Tensor) -> None:
        """Makes the pending task of the envs in ``which`` (bool ``[B]``) the one in play and
        precomputes what the step needs of it."""
        cfg = self.config
        task = self._next_tasks.clone()
        if hasattr(self, "_tasks") and not bool(which.all()):
            task[~which] = self._tasks[~which]
        self._tasks = task
        self._sensors, self._sensor_mask = task.positions, task.mask
        self._mask_f = task.mask.float()
        self._schedule_mask = torch.cat([torch.ones_like(task.mask[:, :1]), task.mask], dim=-1)
        nodes = torch.cat([self._dc.expand(self.num_envs, 1, 2), task.positions], dim=1)
        self._nodes = nodes[..., 0].contiguous(), nodes[..., 1].contiguous()  # DC is node 0
        # Arrival iff a 16-bit uniform integer is below round(p0 2^16) - 2^15, p0 = 1 - e^-lambda0;
        # padded SNs get the lowest threshold, which no draw is below.
        p0 = (1.0 - torch.exp(-task.sample_rate.double())).unsqueeze(-1) * task.mask
        self._arrival_threshold = (torch.round(p0 * 65536) - 32768).to(torch.int32)
        self._solar_prob = task.solar_prob.unsqueeze(-1).to(torch.float32)
        # Observation of the relative positions: (C_u - C_n) / L, zero for padded SNs.
        self._node_scale = (self._schedule_mask.float() / cfg.area_size).repeat(1, 2)
        self._node_offset = -torch.cat(self._nodes, dim=1) * self._node_scale

    # -- reset ------------------------------------------------------------------------------------
    def _initial_state(self) -> dict[str, Tensor]:
        cfg, b, dev = self.config, self.num_envs, self.device
        zeros = torch.zeros(b, cfg.n_max, device=dev)
        return {
            "position": self._dc.expand(b, 2).clone(),
            "speed": torch.zeros(b, 1, device=dev),
            "heading": torch.zeros(b, 1, device=dev),
            "direction": torch.tensor([1.0, 0.0], device=dev).expand(b, 2).clone(),
            "energy": torch.full((b, 1), cfg.e_init, device=dev),
            "mode": torch.ones(b, 1, device=dev),
            "t": torch.zeros(b, 1, dtype=torch.int64, device=dev),
            "sn_has": zeros,
            "sn_age": zeros,
            "uav_has": zeros,
            "uav_age": zeros,
            "aoi": cfg.initial_aoi * self._mask_f,
            "e_c": torch.zeros(b, 1, device=dev),
            "restoring": torch.zeros(b, 1, dtype=torch.bool, device=dev),
        }

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        reset = None if tensordict is None else tensordict.get("_reset", None)
        which = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        if reset is not None:
            which = reset.reshape(self.num_envs)
        self._apply_tasks(which)
        state = self._initial_state()
        if self._state is not None and not bool(which.all()):
            state = {
                k: torch.where(which.view(-1, *[1] * (v.ndim - 1)), v, self._state[k])
                for k, v in state.items()
            }
        self._state = state
        return self._observe(state)

    # -- step -------------------------------------------------------------------------------------
    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        cfg, c, s = self.config, self._c, self._state
        if s is None:
            raise RuntimeError("UAVDataCollectionEnv.step called before reset()")
        move = tensordict.get(K.MOVE).detach().to(torch.float32)  # no gradient through the env
        schedule = tensordict.get(K.SCHEDULE).reshape(self.num_envs, 1).long()
        offload = tensordict.get(K.OFFLOAD).reshape(self.num_envs, 1).long()
        self._check_discrete(schedule, offload)
        bits, u = self._draw()
        working = s["mode"].bool()  # [B, 1]
        scheduled = schedule.bool()

        # 1. arrivals (a new packet replaces the old one) and ageing, in both modes
        tmp = self._scratch
        arrive = tmp.a.copy_(torch.lt(bits, self._arrival_threshold, out=tmp.hit))
        sn_age = (s["sn_age"] + s["sn_has"]).mul_(torch.sub(c.one, arrive, out=tmp.b))
        sn_has = torch.maximum(s["sn_has"], arrive)
        uav_age = s["uav_age"] + s["uav_has"]

        # 2. upload of the scheduled SN: U = Y + 1 and the packet moves to the UAV
        heard, dc_rate = self._links(s["position"], schedule, u)
        target = (schedule - c.one_i).clamp_(min=0)
        target_has = sn_has.gather(1, target)
        received = (heard & scheduled & working).float().mul_(target_has)
        new_age = torch.lerp(uav_age.gather(1, target), sn_age.gather(1, target) + c.one, received)
        uav_age.scatter_(1, target, new_age)
        held = s["uav_has"]
        uav_has = held.scatter(1, target, torch.maximum(held.gather(1, target), received))
        sn_has.scatter_(1, target, target_has - received)

        # 3. offload of the whole buffer: delivered SNs take AoI = U, the others grow by one
        offloading = offload.bool() & working
        tx_time = torch.where(scheduled, c.tx_scheduled, c.tx_alone)
        load = uav_has.sum(-1, keepdim=True).mul_(c.packet_bits)
        delivered = (offloading & (load <= dc_rate * tx_time)).float()
        aoi = s["aoi"] + self._mask_f
        aoi.addcmul_(torch.sub(uav_age, aoi, out=tmp.a), torch.mul(uav_has, delivered, out=tmp.b))
        kept = c.one - delivered
        uav_has.mul_(kept)
        uav_age.mul_(kept)

        # 4-5. flight, energy and mode
        fly = self._fly(s, move, working)
        e_c = torch.addcmul(fly["propulsion"], offloading * tx_time, c.tx_power).mul_(working)
        harvest = torch.where(working, c.solar_air, c.solar_ground)
        harvest.mul_(u[:, _HARVEST] < self._solar_prob)
        energy = (s["energy"] + harvest).sub_(e_c).clamp_(max=cfg.battery_capacity)
        mode = (energy >= torch.where(working, c.energy_low, c.energy_resume)).float()

        # 6. reward: -(w1 sum_n delta + w2 e_c) / T
        reward = torch.addcmul(aoi.sum(-1, keepdim=True).mul_(c.aoi_weight), e_c, c.energy_weight)
        state = {
            "position": fly["position"], "speed": fly["speed"].mul_(mode),
            "heading": fly["heading"], "direction": fly["direction"], "energy": energy,
            "mode": mode, "t": s["t"] + c.one_i,
            "sn_has": sn_has, "sn_age": sn_age, "uav_has": uav_has, "uav_age": uav_age,
            "aoi": aoi, "e_c": e_c, "restoring": ~working,
        }  # fmt: skip
        self._state = state
        out = self._observe(state)
        out.set(K.REWARD, reward.mul_(c.reward_scale))
        return out

    def _links(self, position: Tensor, schedule: Tensor, u: Tensor) -> tuple[Tensor, Tensor]:
        """This slot's channels of the uplink from the scheduled node and of the DC link, both at
        the start-of-slot position: whether the uplink SNR reaches ``xi_th`` (``[B, 1]``) and the
        DC rate ``R_u`` in bit/s (``[B, 1]``)."""
        phy, c = self._physics, self._c
        nodes = torch.cat([schedule, torch.zeros_like(schedule)], dim=-1)  # DC is node 0
        dx = self._nodes[0].gather(1, nodes).sub_(position[:, :1])
        dy = self._nodes[1].gather(1, nodes).sub_(position[:, 1:])
        dist = torch.addcmul(dx * dx, dy, dy).sqrt_()  # [B, 2]: uplink, DC link
        los = u[:, _LOS] < phy.los_probability(dist)
        fading = torch.log1p(-u[:, _FADE]).neg_()  # |h~|^2 ~ Exp(1)
        snr = phy.snr(phy.large_scale_gain(dist, los), fading, c.link_power)
        return snr[:, :1] >= c.uplink_threshold, phy.rate(snr[:, 1:])

    def _fly(self, s: dict[str, Tensor], move: Tensor, working: Tensor) -> dict[str, Tensor]:
        """Flight of the slot (working mode only), with the applied, clipped values:
        ``eq:update_rela_loc`` then clipping to the area; propulsion energy at the start speed."""
        cfg, c, speed = self.config, self._c, s["speed"]
        new_speed = move[:, :1].clamp(0.0, cfg.max_speed).mul_(working)
        turn = move[:, 1:].clamp(-cfg.max_turn, cfg.max_turn).mul_(working)
        heading = torch.remainder(s["heading"] + turn, c.two_pi)
        direction = torch.cat([torch.cos(heading), torch.sin(heading)], dim=-1)
        step_len = (speed + new_speed).mul_(c.half_slot)
        position = torch.addcmul(s["position"], step_len, direction).clamp_(0.0, cfg.area_size)
        accel = (new_speed - speed).mul_(c.inv_slot)
        propulsion = self._physics.propulsion_power(speed, accel).mul_(c.slot)
        return {"position": position, "speed": new_speed, "heading": heading,
                "direction": direction, "propulsion": propulsion}  # fmt: skip

    def _draw(self) -> tuple[Tensor, Tensor]:
        """This slot's random numbers from one draw of 64-bit words: int16 ``[B, N_max]`` uniform
        integers for the arrivals and ``[B, 5]`` uniforms in (0, 1) with 24-bit resolution for the
        two links' LoS and fading draws and the harvest."""
        bits = self._bits.random_(-(2**63), 2**63 - 1, generator=self._generator)
        arrivals = bits.view(torch.int16)[:, : self.config.n_max]
        start = 2 * self._arrival_words
        words = bits.view(torch.int32)[:, start : start + 5]
        uniforms = torch.bitwise_right_shift(words, 8).float().add_(self._c.u_shift)
        return arrivals, uniforms.mul_(self._c.u_scale)

    def _check_discrete(self, schedule: Tensor, offload: Tensor) -> None:
        """Raises on a discrete action out of range (one device sync per step)."""
        c = self._c
        negative = torch.bitwise_or(schedule, offload) < c.zero_i
        if bool((negative | (schedule > c.n_max_i) | (offload > c.one_i)).any()):
            n = self.config.n_max
            bad_schedule = (schedule < 0) | (schedule > n)
            field, allowed, values = (
                ("schedule", f"{{0..{n}}}", schedule[bad_schedule])
                if bool(bad_schedule.any())
                else ("offload", "{0, 1}", offload[(offload < 0) | (offload > 1)])
            )
            raise ValueError(
                f"action {field} out of range: got {values.unique().tolist()}, allowed {allowed}"
            )

    # -- output -----------------------------------------------------------------------------------
    def _observe(self, s: dict[str, Tensor]) -> TensorDict:
        """The output tensordict of a state (reward excluded); the observation follows SPEC 1.5
        with the relative positions as ``[dx_0 .. dx_N, dy_0 .. dy_N]`` (DC first). Features are
        assembled by one concatenation."""
        c, n = self._c, self.config.n_max
        pos, tmp, inv_t = s["position"], self._scratch, c.inv_horizon
        rel = torch.addcmul(
            self._node_offset, pos.repeat_interleave(n + 1, dim=1), self._node_scale, out=tmp.node
        )
        obs = torch.cat(
            [
                rel, s["speed"] * c.inv_speed, s["direction"],
                torch.mul(s["sn_age"], inv_t, out=tmp.a), s["sn_has"],
                torch.mul(s["uav_age"], inv_t, out=tmp.b), s["uav_has"],
                torch.mul(s["aoi"], inv_t, out=tmp.c),
                s["energy"] * c.inv_capacity, s["mode"], s["t"] * inv_t,
            ],
            dim=-1,
        )  # fmt: skip
        state = {
            "position": pos, "speed": s["speed"], "heading": s["heading"],
            "energy": s["energy"], "mode": s["mode"], "t": s["t"],
            "sn_age": s["sn_age"], "sn_has_packet": s["sn_has"].bool(),
            "uav_age": s["uav_age"], "uav_has_packet": s["uav_has"].bool(),
            "aoi": s["aoi"], "sensors": self._sensors, "sensor_mask": self._sensor_mask,
        }  # fmt: skip
        done = s["t"] >= c.horizon_i
        out = {
            K.OBSERVATION: obs,
            K.SCHEDULE_MASK: self._schedule_mask,
            "state": self._tensordict(state),
            "info": self._tensordict({"energy": s["e_c"], "restoring": s["restoring"]}),
            K.DONE: done,
            K.TERMINATED: done.clone(),
            K.TRUNCATED: torch.zeros_like(done),
        }
        return self._tensordict(out)

    def _tensordict(self, entries: dict) -> TensorDict:
        # Every entry is built here with batch shape [B] on the env's device, so the checks of the
        # public constructor (about 10x the cost of a step's arithmetic at small B) are skipped.
        return TensorDict._new_unsafe(entries, batch_size=self.batch_size, device=self.device)

    def get_rng_state(self) -> Tensor:
        """The state of the env's generator (for checkpoints)."""
        return self._generator.get_state()

    def set_rng_state(self, state: Tensor) -> None:
        """Restores :meth:`get_rng_state`'s value."""
        self._generator.set_state(state)

    def _set_seed(self, seed: int | None) -> None:
        self._generator.manual_seed(int(seed))


def make_uav_env(
    batch_size: Sequence[int] | int = 1,
    seed: int | None = None,
    device: torch.device | str | None = None,
    **config: object,
) -> UAVDataCollectionEnv:
    """Builds the env from :class:`UAVEnvConfig` keyword values (the ``env=uav`` config group)."""
    return UAVDataCollectionEnv(
        UAVEnvConfig.from_dict(config), batch_size=batch_size, seed=seed, device=device
    )
