"""The batched solar-powered UAV data-collection environment (SPEC section 1).

One ``step`` is one slot for each of the ``B`` batch elements, each with a task of its own (sensor
layout padded to ``N_max``). All randomness comes from one ``torch.Generator`` on the env's device,
so the same seed and the same actions give the same rollout.

The slot itself is :mod:`uav_torchrl.envs.dynamics` (pure tensor functions, the reference) or,
with ``kernel="cpp"``, the same slot fused into one C++ loop (:mod:`uav_torchrl.envs.slot_kernel`);
this class holds the state, the tasks, the random draws and the specs. Per-sensor state is
float ``[B, N_max]`` (flags as 0/1, published as bool); each slot makes new tensors and never
writes old ones, so rollouts may keep what a step returned. The channel is sampled only for the
scheduled SN and the DC link, and arrivals compare 16-bit uniform integers with a per-sensor
threshold.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from uav_torchrl.envs import dynamics, physics, slot_kernel
from uav_torchrl.envs import keys as K
from uav_torchrl.envs.config import UAVEnvConfig
from uav_torchrl.envs.tasks import Task, check_tasks, default_task

_TASK_FIELDS = ("positions", "mask", "sample_rate", "solar_prob")


class UAVDataCollectionEnv(EnvBase):
    """Batched TorchRL env of a solar-powered UAV collecting status updates (SPEC section 1).

    Args:
        config: the physical and task parameters; ``UAVEnvConfig()`` (paper Table I) by default.
        batch_size: ``[B]``, the number of independent copies (one task each).
        seed: seed of the env's generator; drawn from torch's global RNG when None.
        device: where state and computation live (CPU or CUDA).
        kernel: ``"torch"`` (tensor ops, any device) or ``"cpp"`` (CPU only: the slot fused into
            one C++ loop, several times faster at large ``B``; built on first use, about a
            minute, then cached by PyTorch), or ``"auto"``: ``cpp`` on the CPU, else ``torch``.
            The two round a few floats differently, so a seed reproduces a rollout within one
            kernel.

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
        kernel: Literal["torch", "cpp", "auto"] = "torch",
    ) -> None:
        batch_size = torch.Size([batch_size] if isinstance(batch_size, int) else batch_size)
        if len(batch_size) != 1 or batch_size[0] < 1:
            raise ValueError(f"batch_size={list(batch_size)} must be [B] with B >= 1")
        super().__init__(device=device or "cpu", batch_size=batch_size)
        if kernel not in ("torch", "cpp", "auto"):
            raise ValueError(f"kernel={kernel!r} is not allowed: use 'torch', 'cpp' or 'auto'")
        if kernel == "auto":
            kernel = "cpp" if self.device.type == "cpu" else "torch"
        if kernel == "cpp" and self.device.type != "cpu":
            raise ValueError(f"kernel='cpp' runs on the CPU only, not on device {self.device}")
        self.kernel = kernel
        self.config = cfg = config or UAVEnvConfig()
        self._make_specs()
        dev, b = self.device, self.num_envs
        self._generator = torch.Generator(device=dev)
        # Random bits of a slot: int16 words for the arrivals, then 3 int64 words for 5 uniforms.
        self._arrival_words = (cfg.n_max + 3) // 4
        self._bits = torch.empty(b, self._arrival_words + 3, dtype=torch.int64, device=dev)
        self._dc = torch.tensor(cfg.dc_position, device=dev)
        self._physics = physics.Physics(cfg, dev)
        self._c = dynamics.constants(cfg, dev)
        self._int = {k: torch.tensor(v, device=dev) for k, v in (("zero", 0), ("one", 1),
                     ("n_max", cfg.n_max), ("horizon", cfg.horizon))}  # fmt: skip
        self._u_shift = torch.tensor(2.0**23 + 0.5, device=dev)
        self._u_scale = torch.tensor(2.0**-24, device=dev)
        if kernel == "cpp":
            self._kernel_constants = slot_kernel.constants(self._c, self._physics)
            slot_kernel.load()  # build now rather than in the first step
        self._next_tasks = default_task(cfg).expand(b).clone().to(dev)
        self._apply_tasks(torch.ones(b, dtype=torch.bool, device=dev))
        self._state: dict[str, Tensor] | None = None
        if seed is None:
            seed = int(torch.empty((), dtype=torch.int64).random_().item())
        self.set_seed(seed)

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
        self._schedule_mask = torch.cat([torch.ones_like(task.mask[:, :1]), task.mask], dim=-1)
        nodes = torch.cat([self._dc.expand(self.num_envs, 1, 2), task.positions], dim=1)
        node_x, node_y = nodes[..., 0].contiguous(), nodes[..., 1].contiguous()  # DC is node 0
        # Arrival iff a 16-bit uniform integer is below round(p0 2^16) - 2^15, p0 = 1 - e^-lambda0;
        # padded SNs get the lowest threshold, which no draw is below.
        p0 = (1.0 - torch.exp(-task.sample_rate.double())).unsqueeze(-1) * task.mask
        # Observation of the relative positions: (C_u - C_n) / L, zero for padded SNs.
        node_scale = (self._schedule_mask.float() / cfg.area_size).repeat(1, 2)
        self._task = {
            "arrival_threshold": (torch.round(p0 * 65536) - 32768).to(torch.int32),
            "solar_prob": task.solar_prob.unsqueeze(-1).to(torch.float32),
            "mask": task.mask.float(), "node_x": node_x, "node_y": node_y,
            "node_scale": node_scale, "node_offset": -torch.cat([node_x, node_y], 1) * node_scale,
        }  # fmt: skip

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
            "aoi": cfg.initial_aoi * self._task["mask"],
            "e_c": torch.zeros(b, 1, device=dev),
            "restoring": torch.zeros(b, 1, dtype=torch.bool, device=dev),
            "sn_has_packet": torch.zeros(b, cfg.n_max, dtype=torch.bool, device=dev),
            "uav_has_packet": torch.zeros(b, cfg.n_max, dtype=torch.bool, device=dev),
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
        return self._output(state, dynamics.observe(self._c, self._task, state))

    # -- step -------------------------------------------------------------------------------------
    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self._state is None:
            raise RuntimeError("UAVDataCollectionEnv.step called before reset()")
        move = tensordict.get(K.MOVE).detach().to(torch.float32)  # no gradient through the env
        schedule = tensordict.get(K.SCHEDULE).reshape(self.num_envs, 1).long()
        offload = tensordict.get(K.OFFLOAD).reshape(self.num_envs, 1).long()
        self._check_action(move, schedule, offload)
        arrivals, uniforms = self._draw()
        args = (self._task, self._state, move, schedule, offload, arrivals, uniforms)
        if self.kernel == "cpp":
            state, reward, obs = slot_kernel.step(self._kernel_constants, *args)
        else:
            state, reward, obs = dynamics.step(self._c, self._physics, *args)
        self._state = state
        out = self._output(state, obs)
        out.set(K.REWARD, reward)
        return out

    def _draw(self) -> tuple[Tensor, Tensor]:
        """This slot's random numbers from one draw of 64-bit words: int16 ``[B, N_max]`` uniform
        integers for the arrivals and ``[B, 5]`` uniforms in (0, 1) with 24-bit resolution for the
        two links' LoS and fading draws and the harvest."""
        bits = self._words()
        arrivals = bits.view(torch.int16)[:, : self.config.n_max]
        start = 2 * self._arrival_words
        words = bits.view(torch.int32)[:, start : start + 5]
        uniforms = torch.bitwise_right_shift(words, 8).float().add_(self._u_shift)
        return arrivals, uniforms.mul_(self._u_scale)

    def _words(self) -> Tensor:
        """This slot's random 64-bit words ``[B, W]`` from the env's generator."""
        return self._bits.random_(-(2**63), 2**63 - 1, generator=self._generator)

    def _check_action(self, move: Tensor, schedule: Tensor, offload: Tensor) -> None:
        """Raises on a discrete action out of range or a non-finite move (one device sync per
        step): clipping would pass a NaN through and corrupt the episode's state."""
        c = self._int
        negative = torch.bitwise_or(schedule, offload) < c["zero"]
        discrete_bad = (negative | (schedule > c["n_max"]) | (offload > c["one"])).any()
        if bool(discrete_bad | ~torch.isfinite(move).all()):
            n = self.config.n_max
            bad_schedule = (schedule < 0) | (schedule > n)
            if not bool(discrete_bad):
                values = sorted({str(v) for v in move[~torch.isfinite(move)].tolist()})
                raise ValueError(
                    f"action ('action', 'move') is not finite: got {values}, allowed finite "
                    f"[speed, turn] (clipped to [0, {self.config.max_speed:g}] and "
                    f"[-{self.config.max_turn:g}, {self.config.max_turn:g}])"
                )
            field, allowed, values = (
                ("schedule", f"{{0..{n}}}", schedule[bad_schedule])
                if bool(bad_schedule.any())
                else ("offload", "{0, 1}", offload[(offload < 0) | (offload > 1)])
            )
            raise ValueError(
                f"action {field} out of range: got {values.unique().tolist()}, allowed {allowed}"
            )

    # -- output -----------------------------------------------------------------------------------
    def _output(self, s: dict[str, Tensor], obs: Tensor) -> TensorDict:
        """The output tensordict of a state and its observation (reward excluded)."""
        pos = s["position"]
        state = {
            "position": pos, "speed": s["speed"], "heading": s["heading"],
            "energy": s["energy"], "mode": s["mode"], "t": s["t"],
            "sn_age": s["sn_age"], "sn_has_packet": s["sn_has_packet"],
            "uav_age": s["uav_age"], "uav_has_packet": s["uav_has_packet"],
            "aoi": s["aoi"], "sensors": self._sensors, "sensor_mask": self._sensor_mask,
        }  # fmt: skip
        done = s["t"] >= self._int["horizon"]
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

    def get_state(self) -> dict[str, Tensor]:
        """A copy of the batch's in-flight state (every slot variable of every env, the tasks in
        play and the pending ones), so that a checkpoint taken mid-episode resumes it
        (:meth:`set_state`)."""
        if self._state is None:
            raise RuntimeError("the env has no state before its first reset")
        state = {k: v.clone() for k, v in self._state.items()}
        for prefix, tasks in (("task", self._tasks), ("pending_task", self._next_tasks)):
            for field in _TASK_FIELDS:
                state[f"{prefix}.{field}"] = getattr(tasks, field).clone()
        return state

    def set_state(self, state: dict[str, Tensor]) -> None:
        """Restores :meth:`get_state`'s value; a state of another env (other keys, shapes or
        dtypes) is a ``ValueError`` naming the entry. A state without the tasks (written before
        they were part of it) keeps the env's tasks."""
        if self._state is None:
            self.reset()
        slots = {k: v for k, v in state.items() if "." not in k}
        if set(slots) != set(self._state):
            raise ValueError(
                f"env state keys {sorted(slots)} do not match this env's {sorted(self._state)}"
            )
        tasks = {k: v for k, v in state.items() if "." in k}
        expected = {f"{p}.{f}" for p in ("task", "pending_task") for f in _TASK_FIELDS}
        if tasks and set(tasks) != expected:
            raise ValueError(f"env state task keys {sorted(tasks)}: expected {sorted(expected)}")
        current = {**self._state, **(self.get_state() if tasks else {})}
        for k, v in state.items():
            if v.shape != current[k].shape or v.dtype != current[k].dtype:
                raise ValueError(
                    f"env state {k!r}: {tuple(v.shape)} {v.dtype} does not fit "
                    f"this env's {tuple(current[k].shape)} {current[k].dtype}"
                )
        if tasks:

            def task(prefix: str) -> Task:
                fields = {f: tasks[f"{prefix}.{f}"].to(self.device) for f in _TASK_FIELDS}
                return Task(**fields, batch_size=[self.num_envs])

            self._next_tasks = task("task")
            self._apply_tasks(torch.ones(self.num_envs, dtype=torch.bool, device=self.device))
            self._next_tasks = task("pending_task")
        self._state = {k: v.to(self.device).clone() for k, v in slots.items()}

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
    kernel: Literal["torch", "cpp", "auto"] = "torch",
    **config: object,
) -> UAVDataCollectionEnv:
    """Builds the env from :class:`UAVEnvConfig` keyword values (the ``env=uav`` config group)."""
    return UAVDataCollectionEnv(
        UAVEnvConfig.from_dict(config), batch_size=batch_size, seed=seed, device=device,
        kernel=kernel,
    )  # fmt: skip
