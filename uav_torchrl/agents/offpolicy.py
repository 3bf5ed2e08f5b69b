"""The off-policy half of the trainer's one loop: an agent that owns a replay buffer and its
update schedule (DQN, DDPG, P-DQN).

Each collected batch goes into a TorchRL ``ReplayBuffer`` (``LazyTensorStorage`` on the agent's
device, uniform sampling); once ``warmup_frames`` frames are in, the agent makes
``utd_ratio`` gradient updates per collected frame (counted over the whole run, so a fraction
carries over to the next batch), each on a sampled minibatch, followed by a target-network
update. Exploration modules anneal with the collected frames. The checkpoint keeps the modules
(target networks and exploration state included), the optimizers, the buffer and the counters,
so a resumed run continues exactly.

The update's fixed costs are kept near its arithmetic (docs/benchmarks.md, "Off-policy
training speed"): the minibatches of a batch come from one ``ReplayBuffer.sample`` call
(:meth:`OffPolicyAgent.minibatches`), the gradients are clipped with two foreach calls
(:func:`clip_grad_norm`) and TorchRL's ``SoftUpdate`` steps as one foreach lerp
(:func:`~uav_torchrl.objectives.target.target_step`); each gives the same numbers as the call it
replaces.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterator
from functools import partial
from typing import Any

import torch
from tensordict import NestedKey, TensorDict, TensorDictBase
from torch import Tensor, nn
from torchrl.data import Bounded, LazyTensorStorage, ReplayBuffer, TensorSpec
from torchrl.data.postprocs import MultiStep
from torchrl.modules import AdditiveGaussianModule, EGreedyModule
from torchrl.objectives import LossModule

from uav_torchrl.agents.base import Agent
from uav_torchrl.components import build
from uav_torchrl.envs import keys as K
from uav_torchrl.errors import ConfigError, check_choice, check_number, config_scope
from uav_torchrl.objectives.target import target_step

# What every transition carries besides the agent's own keys.
TRANSITION_KEYS = [
    K.OBSERVATION, ("next", K.OBSERVATION), ("next", K.REWARD), ("next", K.DONE),
    ("next", K.TERMINATED),
]  # fmt: skip


STEPS = "steps_to_next_obs"  # an n-step transition's look-ahead (int64 [*B])


def exploration_schedule(*, eps_init: float, eps_end: float, annealing_frames: int) -> dict:
    """Checked keyword arguments of an annealed TorchRL exploration module."""
    check_number("eps_init", eps_init, 0.0, 1.0)
    check_number("eps_end", eps_end, 0.0, eps_init)
    check_number("annealing_frames", annealing_frames, 1, integer=True)
    return {"eps_init": eps_init, "eps_end": eps_end, "annealing_num_steps": annealing_frames}


def unit_box(size: int, device: str | torch.device | None = None) -> Bounded:
    """The spec of a relaxed action vector in ``[-1, 1]^size`` (what the Gaussian noise is on)."""
    return Bounded(-1.0, 1.0, shape=(size,), device=device)


def egreedy(spec: TensorSpec, *, action_key: NestedKey, action_mask_key: NestedKey | None = None,
            device: str | torch.device | None = None, eps_init: float = 1.0,
            eps_end: float = 0.05, annealing_frames: int = 100_000) -> EGreedyModule:  # fmt: skip
    """``agent.exploration``'s default for DQN and P-DQN: TorchRL's epsilon-greedy on the
    categorical ``action_key`` of ``spec`` (masked by ``action_mask_key``), epsilon annealed
    linearly from ``eps_init`` to ``eps_end`` over ``annealing_frames`` collected frames."""
    schedule = exploration_schedule(eps_init=eps_init, eps_end=eps_end,
                                    annealing_frames=annealing_frames)  # fmt: skip
    return EGreedyModule(spec, **schedule, action_key=action_key, action_mask_key=action_mask_key,
                         device=device)  # fmt: skip


def gaussian(spec: TensorSpec, *, action_key: NestedKey, device: str | torch.device | None = None,
             eps_init: float = 1.0, eps_end: float = 0.1,
             annealing_frames: int = 100_000) -> AdditiveGaussianModule:  # fmt: skip
    """``agent.exploration``'s default for DDPG (and P-DQN's ``agent.parameter_noise``): TorchRL's
    additive Gaussian noise on ``action_key`` (clipped back into ``spec``'s box), its scale
    annealed linearly from ``eps_init`` to ``eps_end`` over ``annealing_frames`` frames."""
    s = exploration_schedule(eps_init=eps_init, eps_end=eps_end, annealing_frames=annealing_frames)
    return AdditiveGaussianModule(
        spec, sigma_init=s["eps_init"], sigma_end=s["eps_end"],
        annealing_num_steps=s["annealing_num_steps"], action_key=action_key, safe=True,
        device=device,
    )  # fmt: skip


def exploration_factory(component: Any, default: Callable[..., nn.Module],
                        field: str) -> Callable[..., nn.Module]:  # fmt: skip
    """An exploration component (``agent.exploration``: a node with a ``_target_``, or the
    default's options) as a factory the agent calls with ``spec``, ``action_key``, ``device``
    (and ``action_mask_key`` for a categorical action). Its module acts on the tensordict in
    place under ``ExplorationType.RANDOM`` and may have ``step(frames)``, which the agent calls
    with the frames of every collected batch (annealing); its buffers are checkpointed."""
    return partial(build, component, default, field)


LOSS_FUNCTIONS = ("l1", "l2", "smooth_l1")  # TorchRL's distance_loss


def build_loss(component: Any, default: type[LossModule], **arguments: Any) -> LossModule:
    """The agent's ``agent.loss`` node (a ``_target_`` of a TorchRL ``LossModule``, TorchRL's
    own by default, or a dict of ``default``'s options) called with ``arguments``: what only the
    agent knows, its networks and how they act (``docs/extending.md`` lists them per agent). The
    node's ``loss_function`` is checked here: TorchRL's losses take any string and fail at the
    first update."""
    loss = build(component, default, "loss", **arguments)
    if not isinstance(loss, LossModule):
        kind = type(loss)
        raise ConfigError("loss._target_", f"{kind.__module__}.{kind.__qualname__}",
                          f"a TorchRL LossModule, e.g. {default.__name__} or a subclass "
                          "(docs/extending.md)", "builds no LossModule")  # fmt: skip
    function = getattr(loss, "loss_function", None)
    if isinstance(function, str):
        check_choice("loss.loss_function", function, LOSS_FUNCTIONS)
    return loss


def n_step_transitions(multi_step: MultiStep, batch: TensorDictBase) -> TensorDictBase:
    """``multi_step(batch)`` for a collected ``[B, T]`` batch, with the done flags of the last
    step of each look-ahead window: TorchRL's ``MultiStep`` shifts the next observation to the
    window's end but keeps each step's own flags, so a window that reaches the episode's end
    would bootstrap from the terminal observation."""
    out = multi_step(batch)
    t = torch.arange(batch.shape[-1], device=batch.device).view(1, -1, 1)
    last = t + out.get(STEPS).reshape(*batch.shape, 1) - 1  # [B, T, 1]
    for key in (K.DONE, K.TERMINATED, K.TRUNCATED):
        out.set(("next", key), batch.get(("next", key)).gather(1, last))
    return out


def clip_grad_norm(parameters: list[Tensor], max_norm: float) -> None:
    """``torch.nn.utils.clip_grad_norm_(parameters, max_norm)`` on one device and dtype, with the
    same arithmetic (the norm of the per-tensor norms, scaled by ``min(max_norm / (norm + 1e-6),
    1)``) and bit for bit its result: its grouping by device and dtype and its checks cost twice
    the arithmetic at these sizes (0.19 ms against 0.07 ms on CartPole's Q-network here)."""
    grads = [p.grad for p in parameters if p.grad is not None]
    if not grads:
        return
    norm = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads, 2.0)), 2.0)
    torch._foreach_mul_(grads, torch.clamp(max_norm / (norm + 1e-6), max=1.0))


class OffPolicyAgent(Agent):
    """Base class of the replay-buffer agents.

    Subclasses build their networks and ``self.loss``, call :meth:`_setup_learning` and
    implement :meth:`learn` (one gradient update on a sampled minibatch, through
    :meth:`_optimize`, which also updates the targets) and :meth:`optimizers`; they list in
    ``buffer_keys`` what their loss reads besides :data:`TRANSITION_KEYS`, and in
    ``exploration`` the modules whose ``step(frames)`` anneals their noise. A subclass whose
    loss draws random numbers sets ``sample_ahead`` False (:meth:`minibatches`).

    Args of :meth:`_setup_replay` (the ``agent.replay`` options):
        buffer_size: transitions the buffer holds (the oldest are overwritten).
        batch_size: transitions per gradient update.
        warmup_frames: collected frames before the first update.
        utd_ratio: gradient updates per collected frame (0.25: one update every 4 frames).
        reward_scale: the rewards are stored multiplied by it (the UAV task's rewards are
            about -10 a slot; Q-values of about -10 / (1 - gamma) slow the fit).
        n_steps: the transitions' look-ahead: the discounted sum of up to ``n_steps`` rewards
            and the observation after them (within one collected batch and one episode).
    """

    buffer_keys: tuple = ()
    exploration: tuple[nn.Module, ...] = ()
    sample_ahead: bool = True

    def _setup_learning(self, policy: nn.Module, target: Callable[..., Any],
                        max_grad_norm: float, replay: dict, gamma: float,
                        device: str | torch.device) -> None:  # fmt: skip
        """The acting policy, the target updater built from ``self.loss``, the gradient clipping
        and the replay buffer (``replay``: :meth:`_setup_replay`'s options; ``gamma`` discounts
        its n-step rewards)."""
        check_number("max_grad_norm", max_grad_norm, 0.0, low_open=True, high_open=True)
        self._policy, self.max_grad_norm = policy, max_grad_norm
        with config_scope("target"):
            self.target = target(self.loss)
        self._target_step = target_step(self.target)
        with config_scope("replay"):
            self._setup_replay(**replay, gamma=gamma, device=device)

    @property
    def policy(self) -> nn.Module:
        return self._policy

    def compile_update(self) -> bool:
        """``torch.compile`` of the loss's forward (``trainer.compile_update=true``): TorchRL's
        losses spend most of a small network's update in TensorDict work (the target
        parameters' ``to_module`` swaps, the Q-network's modules, the TD(0) estimator's
        ``step_mdp``), which the compiled graph does away with; its backward is compiled with
        it. The same arithmetic, not the same rounding: docs/benchmarks.md and docs/results.md
        have its speed and its effect on learning."""
        # tensordict 0.14.3 reads a torch._dynamo option torch 2.13 deprecates, once a trace
        warnings.filterwarnings(
            "ignore", "torch._dynamo.config.inline_inbuilt_nn_modules", FutureWarning
        )
        self._loss_forward = torch.compile(self.loss.forward)
        return True

    def loss_outputs(self, sample: TensorDictBase) -> TensorDictBase:
        """The loss's outputs on ``sample`` (its compiled forward after :meth:`compile_update`)."""
        forward = self.__dict__.get("_loss_forward")
        return self.loss(sample) if forward is None else forward(sample)

    def _setup_replay(self, *, buffer_size: int, batch_size: int, warmup_frames: int,
                      utd_ratio: float, reward_scale: float, n_steps: int = 1, gamma: float,
                      device: str | torch.device) -> None:  # fmt: skip
        check_number("buffer_size", buffer_size, 1, integer=True)
        check_number("batch_size", batch_size, 1, buffer_size, integer=True)
        check_number("warmup_frames", warmup_frames, batch_size, integer=True)
        check_number("utd_ratio", utd_ratio, 0.0, low_open=True, high_open=True)
        check_number("reward_scale", reward_scale, 0.0, low_open=True, high_open=True)
        check_number("n_steps", n_steps, 1, integer=True)
        # no batch_size here: minibatches() gives every sample call its size
        self.buffer = ReplayBuffer(storage=LazyTensorStorage(buffer_size, device=device))
        self.batch_size, self.warmup_frames, self.utd_ratio = batch_size, warmup_frames, utd_ratio
        self.reward_scale = reward_scale
        # n-step returns (TorchRL MultiStep): the losses' TD(0) targets discount by
        # gamma ** steps_to_next_obs
        self.multi_step = MultiStep(gamma, n_steps) if n_steps > 1 else None
        # counters as buffers: they travel with the modules' state in the checkpoint
        self.register_buffer("frames_seen", torch.zeros((), dtype=torch.long))
        self.register_buffer("updates_done", torch.zeros((), dtype=torch.long))

    def learn(self, sample: TensorDictBase) -> dict[str, Tensor]:
        """One gradient update on ``sample`` ``[batch_size]``; returns detached scalar losses
        (``loss_*`` keys become ``loss/*`` metrics)."""
        raise NotImplementedError

    def _optimize(self, loss: Tensor) -> None:
        """One step of every optimizer on ``loss`` (gradients clipped per optimizer to
        ``max_grad_norm``), then the target update. The agents' losses are sums of terms that
        each reach one network only (TorchRL's actor losses hold the critic's weights fixed)."""
        optimizers = list(self.optimizers().values())
        for opt in optimizers:
            opt.zero_grad(set_to_none=True)
        loss.backward()
        self._step_optimizers(optimizers)
        self._target_step()

    def _step_optimizers(self, optimizers: list[torch.optim.Optimizer]) -> None:
        for opt in optimizers:
            clip_grad_norm(opt.param_groups[0]["params"], self.max_grad_norm)
            opt.step()

    def exploration_metrics(self) -> dict[str, float]:
        """The exploration noise now: ``train/epsilon`` and ``train/sigma`` of the exploration
        modules that have an ``eps`` or a ``sigma`` (TorchRL's do; a user's module may not)."""
        out = {}
        for module in self.exploration:
            for attr, name in (("eps", "train/epsilon"), ("sigma", "train/sigma")):
                value = getattr(module, attr, None)
                if isinstance(value, Tensor | float | int):
                    out[name] = float(value)
        return out

    def store(self, batch: TensorDictBase) -> int:
        """Puts a collected ``[B, T]`` batch into the buffer as transitions (n-step ones with
        ``n_steps > 1``; the rewards scaled by ``reward_scale``); returns their count."""
        keys = [*TRANSITION_KEYS, *self.buffer_keys]
        if self.multi_step is not None:
            batch, keys = n_step_transitions(self.multi_step, batch), [*keys, STEPS]
        data = batch.reshape(-1).select(*keys).detach()
        data.set(("next", K.REWARD), data.get(("next", K.REWARD)) * self.reward_scale)
        self.buffer.extend(data)
        return data.numel()

    def minibatches(self, n: int) -> Iterator[TensorDictBase]:
        """``n`` minibatches of ``batch_size`` transitions drawn uniformly from the buffer.

        With ``sample_ahead`` (the default) they are the views of one ``ReplayBuffer.sample`` of
        ``n * batch_size`` rows: a ``sample`` call costs 0.2-0.35 ms here whatever its size
        (sampler, storage, collate), as much as the optimizer step. TorchRL's uniform sampler
        draws its indices with one ``torch.randint`` call, which gives the same numbers for
        ``n * batch_size`` indices at once as for ``n`` calls of ``batch_size``: the minibatches
        are those of ``n`` ``sample`` calls as long as nothing draws random numbers between the
        updates, which a loss that does (DDPG's Gumbel one-hots) says with ``sample_ahead``
        False, and then gets one ``sample`` call per update."""
        if n <= 0:
            return iter(())
        if not self.sample_ahead:
            return (self.buffer.sample(self.batch_size) for _ in range(n))
        return iter(self.buffer.sample(n * self.batch_size).split(self.batch_size))

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        """Stores the batch, anneals the exploration and makes the updates now due."""
        frames = self.store(batch)
        self.frames_seen += frames
        for module in self.exploration:
            if callable(getattr(module, "step", None)):
                module.step(frames)
        learning = int(self.frames_seen) - self.warmup_frames
        due = int(self.utd_ratio * learning) if learning >= 0 else 0
        done = int(self.updates_done)
        losses = [self.learn(sample) for sample in self.minibatches(due - done)]
        self.updates_done.fill_(max(due, done))
        metrics = {
            "train/buffer_frames": float(len(self.buffer)),
            "train/updates": float(self.updates_done),
            **self.exploration_metrics(),
        }
        if losses:
            means = {k: torch.stack([lo[k] for lo in losses]).mean() for k in losses[0]}
            metrics.update({f"loss/{k.removeprefix('loss_')}": float(v) for k, v in means.items()})
        return metrics

    @property
    def actor(self) -> nn.Module:
        """The acting policy (``uav_torchrl.evaluate`` runs it; exploration is off under
        ``ExplorationType.DETERMINISTIC``)."""
        return self.policy

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        raise NotImplementedError

    def checkpoint_state(self) -> dict[str, Any]:
        """Modules, optimizers, the target updater and the buffer's filled rows with its write
        cursor (the storage's ``state_dict`` would hold all ``buffer_size`` rows, filled or
        not)."""
        return {
            "modules": self.state_dict(),
            "optimizers": {k: o.state_dict() for k, o in self.optimizers().items()},
            "target": self.target.state_dict(),  # a hard update's counter
            "buffer": {
                "data": self.buffer[: len(self.buffer)].to_dict(),
                "writer": self.buffer.writer.state_dict(),
            },
        }

    def load_checkpoint_state(self, state: dict[str, Any]) -> None:
        self.load_state_dict(state["modules"])
        for name, optimizer in self.optimizers().items():
            optimizer.load_state_dict(state["optimizers"][name])
        self.target.load_state_dict(state["target"])
        data = TensorDict.from_dict(state["buffer"]["data"], auto_batch_size=True, batch_dims=1)
        self.buffer.empty()
        if data.numel():  # rows in storage order, then the cursor where the next write goes
            self.buffer.extend(data)
        self.buffer.writer.load_state_dict(state["buffer"]["writer"])
