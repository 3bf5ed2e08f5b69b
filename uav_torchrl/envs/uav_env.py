"""The batched solar-powered UAV data-collection environment (SPEC section 1).

One ``step`` is one slot for each of the ``B`` batch elements, each with a task of its own (sensor
layout padded to ``N_max``). All randomness comes from one ``torch.Generator`` on the env's device,
so the same seed and the same actions give the same rollout. State is held in the env and never
written in place: each step makes new tensors, so rollouts may keep references to them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from uav_torchrl.envs import keys as K
from uav_torchrl.envs import physics
from uav_torchrl.envs.config import UAVEnvConfig
from uav_torchrl.envs.tasks import Task, default_task

# Columns of the per-step float uniforms.
_UP_LOS, _UP_FADE, _DC_LOS, _DC_FADE, _HARVEST = range(5)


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
        n, dev = cfg.n_max, self.device
        self._generator = torch.Generator(device=dev)
        self._uniforms = torch.empty(self.num_envs, 5, device=dev)
        self._bits = torch.empty(self.num_envs, (n + 3) // 4, dtype=torch.int64, device=dev)
        self._dc = torch.tensor(cfg.dc_position, device=dev)
        self._sn_index = torch.arange(n, device=dev)
        self._env_index = torch.arange(self.num_envs, device=dev)
        self._solar_air = physics.solar_energy(cfg.altitude, cfg)
        self._solar_ground = physics.solar_energy(0.0, cfg)
        self._uplink_threshold = physics.db_to_linear(cfg.snr_threshold_db)
        self._tx_time = cfg.slot_duration - cfg.schedule_duration
        self._next_tasks = default_task(cfg).expand(self.num_envs).clone().to(dev)
        self._apply_tasks(torch.ones(self.num_envs, dtype=torch.bool, device=dev))
        self._state: dict[str, Tensor] | None = None
        if seed is None:
            seed = int(torch.empty((), dtype=torch.int64).random_().item())
        self.set_seed(seed)

    @property
    def num_envs(self) -> int:
        """``B``."""
        return self.batch_size[0]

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

        self.full_observation_spec_unbatched = Composite(
            observation=real(cfg.observation_dim),
            schedule_mask=boolean(n + 1),
            state=Composite(
                position=real(2),
                speed=real(1),
                heading=real(1),
                energy=real(1),
                mode=real(1),
                aoi=real(n),
                sn_age=real(n),
                sn_has_packet=boolean(n),
                uav_age=real(n),
                uav_has_packet=boolean(n),
                sensors=real(n, 2),
                sensor_mask=boolean(n),
                t=real(1, dtype=torch.int64),
            ),
            info=Composite(energy=real(1), restoring=boolean(1)),
        )
        self.full_action_spec_unbatched = Composite(
            action=Composite(
                move=Bounded(
                    low=torch.tensor([0.0, -cfg.max_turn]),
                    high=torch.tensor([cfg.max_speed, cfg.max_turn]),
                    shape=(2,),
                ),
                schedule=Categorical(n + 1),
                offload=Categorical(2),
            )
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
        cfg = self.config
        ids = self._env_index if env_ids is None else torch.as_tensor(env_ids, device=self.device)
        tasks = tasks.to(self.device)
        if tasks.positions.shape != (len(ids), cfg.n_max, 2) or tasks.mask.shape != (
            len(ids),
            cfg.n_max,
        ):
            raise ValueError(
                f"tasks.positions must be [{len(ids)}, {cfg.n_max}, 2] and tasks.mask "
                f"[{len(ids)}, {cfg.n_max}] (one row per env id, padded to max_sensors), got "
                f"{list(tasks.positions.shape)} and {list(tasks.mask.shape)}"
            )
        inside = ((tasks.positions >= 0) & (tasks.positions <= cfg.area_size)).all(-1)
        checks = {
            f"tasks.positions (inside [0, area_size={cfg.area_size}]^2)": (
                inside | ~tasks.mask
            ).all(),
            "tasks.mask (at least one sensor per task)": tasks.mask.any(-1).all(),
            "tasks.sample_rate (>= 0)": (tasks.sample_rate >= 0).all(),
            "tasks.solar_prob (in [0, 1])": (
                (tasks.solar_prob >= 0) & (tasks.solar_prob <= 1)
            ).all(),
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"{name}: out of range in the given tasks")
        pending = self._next_tasks.clone()
        pending[ids] = tasks
        pending.positions = pending.positions * pending.mask[..., None]
        self._next_tasks = pending

    def _apply_tasks(self, which: Tensor) -> None:
        """Makes the pending task of the envs in ``which`` (bool ``[B]``) the one in play."""
        task = self._next_tasks.clone()
        if hasattr(self, "_tasks") and not bool(which.all()):
            keep = ~which
            task[keep] = self._tasks[keep]
        self._tasks = task
        self._sensors = task.positions
        self._sensor_mask = task.mask
        self._schedule_mask = torch.cat([torch.ones_like(task.mask[:, :1]), task.mask], dim=-1)
        # Arrival iff a 16-bit uniform integer is below round(p0 2^16) - 2^15, p0 = 1 - e^-lambda0.
        p0 = 1.0 - torch.exp(-task.sample_rate.double())
        self._arrival_threshold = (torch.round(p0 * 65536) - 32768).to(torch.int32).unsqueeze(-1)
        self._solar_prob = task.solar_prob.unsqueeze(-1).to(torch.float32)
        self._mask_scaled = (task.mask / self.config.area_size).unsqueeze(-1)
        self._neg_sensors_scaled = -task.positions * self._mask_scaled

    # -- reset ------------------------------------------------------------------------------------
    def _initial_state(self) -> dict[str, Tensor]:
        cfg, shape, dev = self.config, (self.num_envs,), self.device
        zeros = torch.zeros(*shape, cfg.n_max, device=dev)
        no_packet = torch.zeros(*shape, cfg.n_max, dtype=torch.bool, device=dev)
        return {
            "position": self._dc.expand(*shape, 2).clone(),
            "speed": torch.zeros(*shape, 1, device=dev),
            "heading": torch.zeros(*shape, 1, device=dev),
            "energy": torch.full((*shape, 1), cfg.e_init, device=dev),
            "mode": torch.ones(*shape, 1, device=dev),
            "t": torch.zeros(*shape, 1, dtype=torch.int64, device=dev),
            "sn_has_packet": no_packet,
            "sn_age": zeros,
            "uav_has_packet": no_packet,
            "uav_age": zeros,
            "aoi": torch.full_like(zeros, cfg.initial_aoi) * self._sensor_mask,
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
            energy = torch.where(which[:, None], 0.0, self._last_energy)
            restoring = self._last_restoring & ~which[:, None]
        else:
            energy = torch.zeros(self.num_envs, 1, device=self.device)
            restoring = torch.zeros(self.num_envs, 1, dtype=torch.bool, device=self.device)
        self._commit(state, energy, restoring)
        return self._observe(state, energy, restoring, state["t"] >= self.config.horizon)

    # -- step -------------------------------------------------------------------------------------
    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        cfg, s = self.config, self._state
        if s is None:
            raise RuntimeError("UAVDataCollectionEnv.step called before reset()")
        move = tensordict.get(K.MOVE)
        schedule = tensordict.get(K.SCHEDULE).reshape(self.num_envs, 1)
        offload = tensordict.get(K.OFFLOAD).reshape(self.num_envs, 1)
        self._check_discrete(schedule, offload)
        bits, u = self._draw()
        working = s["mode"] > 0.5  # [B, 1]

        # 1. arrivals and ageing (both modes); 16-bit uniforms against the per-env threshold
        arrive = (bits < self._arrival_threshold) & self._sensor_mask
        sn_age = (s["sn_age"] + s["sn_has_packet"]) * ~arrive
        sn_has = s["sn_has_packet"] | arrive
        uav_age = s["uav_age"] + s["uav_has_packet"]

        # 2. upload of the scheduled SN: channel drawn for that link only, at the start position
        pos = s["position"]
        target = (schedule - 1).clamp_(min=0)  # [B, 1]
        dist = torch.linalg.vector_norm(
            pos - self._sensors[self._env_index, target[:, 0]], dim=-1, keepdim=True
        )
        gain = physics.large_scale_gain(
            dist, u[:, _UP_LOS : _UP_LOS + 1] < physics.los_probability(dist, cfg), cfg
        )
        fading = -torch.log1p(-u[:, _UP_FADE : _UP_FADE + 1])
        heard = physics.snr(gain, fading, cfg.sensor_tx_power, cfg) >= self._uplink_threshold
        target_has = sn_has.gather(1, target)
        received = heard & target_has & (schedule > 0) & working
        uav_age.scatter_(
            1,
            target,
            torch.where(received, sn_age.gather(1, target) + 1.0, uav_age.gather(1, target)),
        )
        uav_has = s["uav_has_packet"].scatter(
            1, target, s["uav_has_packet"].gather(1, target) | received
        )
        sn_has.scatter_(1, target, target_has & ~received)

        # 3. offload of the whole buffer to the DC
        offloading = (offload == 1) & working
        tx_time = torch.where(schedule > 0, self._tx_time, cfg.slot_duration)
        dc_dist = torch.linalg.vector_norm(pos - self._dc, dim=-1, keepdim=True)
        dc_gain = physics.large_scale_gain(
            dc_dist, u[:, _DC_LOS : _DC_LOS + 1] < physics.los_probability(dc_dist, cfg), cfg
        )
        rate = physics.transmission_rate(dc_gain, -torch.log1p(-u[:, _DC_FADE : _DC_FADE + 1]), cfg)
        load = cfg.packet_bits * uav_has.sum(-1, keepdim=True)
        keep = ~(
            offloading & (load <= rate * tx_time)
        )  # [B, 1]: False where the buffer was delivered
        grown = s["aoi"] + self._sensor_mask
        aoi = grown + (uav_has & ~keep) * (uav_age - grown)
        uav_has = uav_has & keep
        uav_age = uav_age * keep

        # 4. flight (working mode only), applied values clipped to the bounds
        speed = s["speed"]
        new_speed = move[:, :1].clamp(0.0, cfg.max_speed) * working
        turn = move[:, 1:].clamp(-cfg.max_turn, cfg.max_turn) * working
        heading = torch.remainder(s["heading"] + turn, 2 * math.pi)
        step_len = (speed + new_speed) * (0.5 * cfg.slot_duration)
        direction = torch.cat([torch.cos(heading), torch.sin(heading)], dim=-1)
        position = torch.addcmul(pos, step_len, direction).clamp_(0.0, cfg.area_size)

        # 5. energy: propulsion at the start-of-slot speed plus transmission; solar harvest
        accel = (new_speed - speed) / cfg.slot_duration
        e_c = (
            cfg.slot_duration * physics.propulsion_power(speed, accel, cfg)
            + offloading * tx_time * cfg.tx_power
        ) * working
        harvest = u[:, _HARVEST : _HARVEST + 1] < self._solar_prob
        e_h = torch.where(working, self._solar_air, self._solar_ground) * harvest
        energy = torch.clamp(s["energy"] + e_h - e_c, max=cfg.battery_capacity)
        threshold = torch.where(working, cfg.energy_low, cfg.energy_resume)
        mode = (energy >= threshold).float()
        new_speed = new_speed * mode

        # 6. reward and time
        reward = (
            -(cfg.aoi_weight * aoi.sum(-1, keepdim=True) + cfg.energy_weight * e_c) / cfg.horizon
        )
        t = s["t"] + 1
        state = {
            "position": position,
            "speed": new_speed,
            "heading": heading,
            "energy": energy,
            "mode": mode,
            "t": t,
            "sn_has_packet": sn_has,
            "sn_age": sn_age,
            "uav_has_packet": uav_has,
            "uav_age": uav_age,
            "aoi": aoi,
        }
        restoring = ~working
        self._commit(state, e_c, restoring)
        done = t >= cfg.horizon
        return self._observe(state, e_c, restoring, done, reward)

    def _draw(self) -> tuple[Tensor, Tensor]:
        """This slot's random numbers: int16 ``[B, N_max]`` uniform bits for the arrivals and float
        ``[B, 5]`` uniforms for the two links' LoS and fading draws and the harvest."""
        self._bits.random_(-(2**63), 2**63 - 1, generator=self._generator)
        u = torch.rand(
            self._uniforms.shape, generator=self._generator, device=self.device, out=self._uniforms
        )
        return self._bits.view(torch.int16)[:, : self.config.n_max], u

    def _check_discrete(self, schedule: Tensor, offload: Tensor) -> None:
        """Raises on a discrete action out of range (one device sync per step)."""
        n = self.config.n_max
        bad_schedule = (schedule < 0) | (schedule > n)
        bad_offload = (offload < 0) | (offload > 1)
        if bool((bad_schedule | bad_offload).any()):
            field, allowed, values = (
                ("schedule", f"{{0..{n}}}", schedule[bad_schedule])
                if bool(bad_schedule.any())
                else ("offload", "{0, 1}", offload[bad_offload])
            )
            raise ValueError(
                f"action {field} out of range: got {values.unique().tolist()}, allowed {allowed}"
            )

    # -- helpers ----------------------------------------------------------------------------------
    def _commit(self, state: dict[str, Tensor], energy: Tensor, restoring: Tensor) -> None:
        self._state, self._last_energy, self._last_restoring = state, energy, restoring

    def _observe(
        self,
        s: dict[str, Tensor],
        energy: Tensor,
        restoring: Tensor,
        done: Tensor,
        reward: Tensor | None = None,
    ) -> TensorDict:
        """The output tensordict; ``"observation"`` is written piece by piece into one buffer."""
        cfg, n, inv_t = self.config, self.config.n_max, 1.0 / self.config.horizon
        obs = torch.empty(self.num_envs, cfg.observation_dim, device=self.device)
        pos = s["position"]
        torch.mul(pos - self._dc, 1.0 / cfg.area_size, out=obs[:, :2])
        rel = obs[:, 2 : 2 + 2 * n].view(self.num_envs, n, 2)
        torch.addcmul(self._neg_sensors_scaled, pos[:, None, :], self._mask_scaled, out=rel)
        o = 2 + 2 * n
        torch.mul(s["speed"], 1.0 / cfg.max_speed, out=obs[:, o : o + 1])
        torch.cos(s["heading"], out=obs[:, o + 1 : o + 2])
        torch.sin(s["heading"], out=obs[:, o + 2 : o + 3])
        o += 3
        torch.mul(s["sn_age"], inv_t, out=obs[:, o : o + n])
        obs[:, o + n : o + 2 * n].copy_(s["sn_has_packet"])
        torch.mul(s["uav_age"], inv_t, out=obs[:, o + 2 * n : o + 3 * n])
        obs[:, o + 3 * n : o + 4 * n].copy_(s["uav_has_packet"])
        torch.mul(s["aoi"], inv_t, out=obs[:, o + 4 * n : o + 5 * n])
        o += 5 * n
        torch.mul(s["energy"], 1.0 / cfg.battery_capacity, out=obs[:, o : o + 1])
        obs[:, o + 1 : o + 2].copy_(s["mode"])
        torch.mul(s["t"], inv_t, out=obs[:, o + 2 : o + 3])
        batch = self.batch_size
        out = {
            K.OBSERVATION: obs,
            K.SCHEDULE_MASK: self._schedule_mask,
            "state": TensorDict(
                dict(s, sensors=self._sensors, sensor_mask=self._sensor_mask),
                batch_size=batch,
                device=self.device,
            ),
            "info": TensorDict(
                {"energy": energy, "restoring": restoring}, batch_size=batch, device=self.device
            ),
            K.DONE: done,
            K.TERMINATED: done.clone(),
            K.TRUNCATED: torch.zeros_like(done),
        }
        if reward is not None:
            out[K.REWARD] = reward
        return TensorDict(out, batch_size=batch, device=self.device)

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
