"""CADRL (paper IV-B.1, SPEC 4): the spec-driven hybrid actor, a critic, GAE, and an update rule.

The update rule is the ``agent/loss`` config choice: :class:`TRPOUpdate` (the paper: TRPO on the
actor heads, the critic by Adam regression on GAE targets in minibatches) or :class:`PPOUpdate`
(TorchRL's ``ClipPPOLoss`` on the same actor and critic), so a loss swaps from the command line.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.envs import EnvBase
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from uav_torchrl.agents.base import Agent
from uav_torchrl.agents.warm_start import run_warm_start
from uav_torchrl.components import build
from uav_torchrl.envs import TaskSampler, UAVDataCollectionEnv
from uav_torchrl.envs import keys as K
from uav_torchrl.errors import ConfigError, check_choice, check_number, check_widths, config_scope
from uav_torchrl.modules import (
    GaussianParams,
    SensorAttention,
    SensorScorer,
    as_critic,
    make_actor,
    make_critic,
    make_logits,
    make_trunk,
)
from uav_torchrl.objectives import TRPOLoss, fit_critic
from uav_torchrl.training.checkpoint import CheckpointError, load_checkpoint
from uav_torchrl.training.resume import checkpoint_path


def _minibatches(n: int, size: int, device: torch.device) -> list[torch.Tensor]:
    """A random partition of ``range(n)`` into chunks of ``size`` (torch's global RNG)."""
    return list(torch.randperm(n, device=device).split(size))


def _normalized(advantage: torch.Tensor) -> torch.Tensor:
    return (advantage - advantage.mean()) / (advantage.std() + 1e-8)


class TRPOUpdate:
    """One TRPO iteration on an on-policy batch ``[B, T]`` (Schulman et al., 2015): GAE, the
    natural-gradient actor step with a KL line search, then ``critic_epochs`` of Adam on the
    critic in minibatches of ``minibatch_size``.

    Args:
        actor, critic: the agent's modules.
        gamma, lmbda: GAE discount and lambda.
        max_kl, damping, cg_iters, backtrack_iters, backtrack_coeff, kl_constraint,
            fisher_fraction, fvp: TRPO options (see :class:`~uav_torchrl.objectives.TRPOLoss`).
        critic_lr, critic_epochs, minibatch_size: the critic's regression.
        normalize_advantage: standardise advantages over the batch before the actor step.
    """

    def __init__(
        self, actor: nn.Module, critic: nn.Module, *, gamma: float = 0.99, lmbda: float = 0.95,
        max_kl: float = 0.01, damping: float = 0.1, cg_iters: int = 10, backtrack_iters: int = 10,
        backtrack_coeff: float = 0.5, kl_constraint: str = "joint", fisher_fraction: float = 1.0,
        fvp: str = "gauss_newton", critic_lr: float = 1e-3,
        critic_epochs: int = 5, minibatch_size: int = 64, normalize_advantage: bool = True,
    ) -> None:  # fmt: skip
        check_number("critic_lr", critic_lr, 0.0, low_open=True, high_open=True)
        check_number("critic_epochs", critic_epochs, 1, integer=True)
        check_number("minibatch_size", minibatch_size, 1, integer=True)
        self.loss = TRPOLoss(
            actor, critic, max_kl=max_kl, damping=damping, cg_iters=cg_iters,
            backtrack_iters=backtrack_iters, backtrack_coeff=backtrack_coeff,
            kl_constraint=kl_constraint, fisher_fraction=fisher_fraction, fvp=fvp,
        )  # fmt: skip
        self.loss.make_value_estimator(ValueEstimators.GAE, gamma=gamma, lmbda=lmbda)
        self.critic = critic
        self.optimizer = torch.optim.Adam(critic.parameters(), lr=critic_lr, fused=True)
        self.critic_epochs, self.minibatch_size = critic_epochs, minibatch_size
        self.normalize_advantage = normalize_advantage

    def __call__(self, batch: TensorDictBase) -> dict[str, float]:
        with torch.no_grad():
            self.loss.value_estimator(batch)
        flat = batch.reshape(-1)
        actor_batch = flat.clone(False)
        if self.normalize_advantage:
            actor_batch.set("advantage", _normalized(flat.get("advantage")))
        info = self.loss.update_actor(actor_batch)
        metrics = {f"loss/{k}": float(v) for k, v in info.items()}
        metrics.update(self._fit_critic(flat))
        return metrics

    def _fit_critic(self, flat: TensorDictBase) -> dict[str, float]:
        (key,) = self.critic.in_keys
        inputs, target = flat.get(key), flat.get("value_target").reshape(-1, 1)
        return fit_critic(
            self.critic.module,
            self.optimizer,
            inputs,
            target,
            self.critic_epochs,
            self.minibatch_size,
            self.loss.critic_coef,
        )

    def state_dict(self) -> dict[str, Any]:
        return {"critic_optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.optimizer.load_state_dict(state["critic_optimizer"])


class PPOUpdate:
    """Clipped PPO (TorchRL ``ClipPPOLoss``) on the same actor and critic: ``epochs`` passes of
    Adam over minibatches of the on-policy batch.

    Args:
        actor, critic: the agent's modules.
        gamma, lmbda: GAE discount and lambda.
        clip_epsilon, entropy_coef, critic_coef: ``ClipPPOLoss`` options.
        lr, epochs, minibatch_size, max_grad_norm: the optimisation.
        normalize_advantage: standardise advantages per minibatch (ClipPPOLoss's option).
    """

    def __init__(
        self, actor: nn.Module, critic: nn.Module, *, gamma: float = 0.99, lmbda: float = 0.95,
        clip_epsilon: float = 0.2, entropy_coef: float = 0.0, critic_coef: float = 0.5,
        lr: float = 3e-4, epochs: int = 10, minibatch_size: int = 64, max_grad_norm: float = 0.5,
        normalize_advantage: bool = True,
    ) -> None:  # fmt: skip
        check_number("clip_epsilon", clip_epsilon, 0.0, low_open=True, high_open=True)
        check_number("entropy_coef", entropy_coef, 0.0, high_open=True)
        check_number("critic_coef", critic_coef, 0.0, high_open=True)
        check_number("lr", lr, 0.0, low_open=True, high_open=True)
        check_number("epochs", epochs, 1, integer=True)
        check_number("minibatch_size", minibatch_size, 1, integer=True)
        check_number("max_grad_norm", max_grad_norm, 0.0, low_open=True, high_open=True)
        self.loss = ClipPPOLoss(
            actor, critic, clip_epsilon=clip_epsilon, entropy_bonus=entropy_coef > 0,
            entropy_coeff=entropy_coef, critic_coeff=critic_coef,
            normalize_advantage=normalize_advantage,
        )  # fmt: skip
        self.loss.make_value_estimator(ValueEstimators.GAE, gamma=gamma, lmbda=lmbda)
        self.optimizer = torch.optim.Adam(self.loss.parameters(), lr=lr)
        self.epochs, self.minibatch_size, self.max_grad_norm = epochs, minibatch_size, max_grad_norm

    def __call__(self, batch: TensorDictBase) -> dict[str, float]:
        sums: dict[str, float] = {}
        count = 0
        for _ in range(self.epochs):
            with torch.no_grad():
                self.loss.value_estimator(batch)
            flat = batch.reshape(-1)
            for idx in _minibatches(flat.numel(), self.minibatch_size, flat.device):
                out = self.loss(flat[idx])
                total = sum(v for k, v in out.items() if k.startswith("loss_"))
                self.optimizer.zero_grad(set_to_none=True)
                total.backward()
                torch.nn.utils.clip_grad_norm_(self.loss.parameters(), self.max_grad_norm)
                self.optimizer.step()
                for k, v in out.items():
                    if v.numel() == 1:
                        sums[k] = sums.get(k, 0.0) + float(v.detach())
                count += 1
        return {f"loss/{k.removeprefix('loss_')}": v / count for k, v in sums.items()}

    def state_dict(self) -> dict[str, Any]:
        return {"optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.optimizer.load_state_dict(state["optimizer"])


class CADRL(Agent):
    """The compound-action agent: actor (shared trunk, one head per action leaf), critic and an
    update rule built by ``loss`` (a partial of :class:`TRPOUpdate` or :class:`PPOUpdate`).

    Args:
        env: the training env (its action and observation specs shape the networks).
        loss: builds the update rule from ``actor=`` and ``critic=`` (plus ``gamma``, ``lmbda``).
        actor: keyword options of :func:`~uav_torchrl.modules.make_actor` (``trunk``: the trunk
            component, ``heads``: ``{"continuous", "categorical"}`` components, see
            docs/extending.md; a config from before them gives ``trunk_cells``, ``activation``,
            ``scale``, ``init_scale`` instead), plus
            ``schedule_head``: ``"linear"`` (the paper's: a linear layer on the trunk),
            ``"per_sensor"`` (adds a :class:`~uav_torchrl.modules.SensorScorer`, one MLP of
            ``scorer_cells`` shared by the sensors; UAV env, factorized discrete heads) or
            ``"auto"`` (``per_sensor`` where it applies, else ``linear``; the ``agent=cadrl``
            config's choice). Without the key: ``linear``.
        critic: the critic component, called with ``observation_dim`` (see
            :func:`~uav_torchrl.modules.as_critic` for what it may return), or a dict of
            :func:`~uav_torchrl.modules.make_critic`'s options (a config from before it).
        gamma, lmbda: GAE parameters (paper Table II: 0.99 and 0.95).
        tasks: domain randomisation (``agent=cadrl_dr``): task options of
            :meth:`~uav_torchrl.envs.TaskSampler.from_options`; every episode of the training
            env then plays a task drawn from them. None: the env's own task.
        init_from: a train run (its dir or ``checkpoints/last.pt``; CADRL or MLCADRL) whose
            actor, and critic when it trained one, this agent starts from (``agent=tlcadrl``:
            transfer learning). None: fresh networks.
        warm_start: options of :class:`~uav_torchrl.agents.warm_start.HeuristicWarmStart`
            (``agent=cadrl_warm``): the actor cloned from the AoI heuristic's actions and the
            critic fitted to its returns, on demonstrations played in ``env`` before training
            (their frames count in the run's budget). None: no warm start.
        device: where the networks live.
    """

    def __init__(
        self, env: EnvBase, loss: Callable[..., Any], actor: dict | None = None,
        critic: dict | None = None, gamma: float = 0.99, lmbda: float = 0.95,
        tasks: dict | None = None, init_from: str | None = None,
        warm_start: dict | None = None, device: str | torch.device = "cpu",
    ) -> None:  # fmt: skip
        super().__init__()
        check_number("gamma", gamma, 0.0, 1.0)
        check_number("lmbda", lmbda, 0.0, 1.0)
        obs_dim = env.observation_spec[K.OBSERVATION].shape[-1]
        mask_key = K.SCHEDULE_MASK if K.SCHEDULE_MASK in env.observation_spec else None
        with config_scope("actor"):
            self.actor = self._make_actor(env, obs_dim, mask_key, dict(actor or {}), device)
        self.critic = as_critic(build(critic, make_critic, "critic", observation_dim=obs_dim),
                                device)  # fmt: skip
        with config_scope("loss"):
            self.rule = loss(actor=self.actor, critic=self.critic, gamma=gamma, lmbda=lmbda)
        self.sampler: TaskSampler | None = None
        if tasks is not None:
            if not isinstance(env, UAVDataCollectionEnv):
                raise ValueError("agent.tasks (domain randomisation) needs the UAV env (env=uav)")
            with config_scope("tasks"):
                self.sampler = TaskSampler.from_options(env.config, tasks)
            object.__setattr__(self, "_env", env)  # a reference, not a submodule
            env.set_tasks(self.sampler.sample(env.num_envs))
        if init_from:
            self._initialize_from(Path(init_from))
        if warm_start is not None:

            def new_tasks() -> None:  # domain randomisation: every round plays new tasks
                env.set_tasks(self.sampler.sample(env.num_envs))

            run_warm_start(self, warm_start, self.actor, self.critic, env, gamma,
                           new_tasks if self.sampler else None)  # fmt: skip

    def _initialize_from(self, run: Path) -> None:
        """Copies the actor (and a trained critic) of another run's checkpoint."""
        payload = load_checkpoint(checkpoint_path(run))
        modules = payload["agent"]["modules"]
        for prefix in ("actor.", "maml.actor."):  # CADRL, MLCADRL
            actor = {k.removeprefix(prefix): v for k, v in modules.items() if k.startswith(prefix)}
            if actor:
                break
        critic = {k.removeprefix("critic."): v for k, v in modules.items()
                  if k.startswith("critic.")}  # fmt: skip
        trained_critic = payload["config"]["agent"].get("baseline", "critic") == "critic"
        try:
            self.actor.load_state_dict(actor)
            if critic and trained_critic:
                self.critic.load_state_dict(critic)
        except RuntimeError as err:
            raise CheckpointError(
                f"agent.init_from={run}: its networks do not fit this agent's (both need the "
                f"same env.max_sensors and actor/critic options): {str(err).splitlines()[0]}"
            ) from err

    @staticmethod
    def _make_actor(env: EnvBase, obs_dim: int, mask_key: str | None, actor: dict,
                    device: str | torch.device) -> nn.Module:  # fmt: skip
        # no key: the paper's actor, as checkpoints from before the option was added were built
        head, cells = actor.pop("schedule_head", "linear"), actor.pop("scorer_cells", (64, 64))
        for node, old_keys in (("trunk", ("trunk_cells", "activation")),
                               ("heads", ("scale", "init_scale"))):  # fmt: skip
            given = [k for k in old_keys if k in actor]
            if node in actor and given:  # a config from before the components, and a node
                raise ConfigError(given[0], actor[given[0]], f"the {node} node's own key "
                                  f"(agent.actor.{node}...)", "is an old key")  # fmt: skip
        if "trunk" in actor:  # a component (agent.actor.trunk), or the default's options
            actor["trunk"] = partial(build, actor["trunk"], make_trunk, "trunk")
        given = dict(actor.pop("heads", None) or {})  # agent.actor.heads.<kind>: components
        if set(given) - {"continuous", "categorical"}:
            raise ConfigError("heads", sorted(given), "the kinds continuous, categorical",
                              "names an unknown kind")  # fmt: skip
        defaults = {"continuous": partial(GaussianParams, scale=actor.pop("scale", "param"),
                                          init_scale=actor.pop("init_scale", 1.0)),
                    "categorical": make_logits}  # fmt: skip
        actor["heads"] = {kind: partial(build, given.get(kind), default, f"heads.{kind}")
                          for kind, default in defaults.items()}  # fmt: skip
        encoder, heads = actor.pop("encoder", "none"), actor.pop("attention_heads", 2)
        check_choice("encoder", encoder, ("none", "attention"))
        if encoder == "attention":
            if mask_key is None:
                raise ValueError("actor.encoder=attention needs the UAV env (env=uav)")
            check_number("attention_heads", heads, 1, integer=True)
            n_max = env.observation_spec[K.SCHEDULE_MASK].shape[-1] - 1
            actor["encoder"] = SensorAttention(n_max, check_widths("scorer_cells", cells),
                                               heads).to(device)  # fmt: skip
        check_choice("schedule_head", head, ("auto", "linear", "per_sensor"))
        if head == "auto":
            factorized = actor.get("discrete_head", "factorized") == "factorized"
            head = "per_sensor" if mask_key is not None and factorized else "linear"
        if head == "per_sensor":
            if mask_key is None:
                raise ValueError("actor.schedule_head=per_sensor needs the UAV env (env=uav)")
            n_max = env.observation_spec[K.SCHEDULE_MASK].shape[-1] - 1
            cells = check_widths("scorer_cells", cells)
            actor["schedule_scorer"] = SensorScorer(n_max, cells).to(device)
        return make_actor(env.full_action_spec_unbatched, obs_dim, mask_key=mask_key,
                          from_root=True, device=device, **actor)  # fmt: skip

    @property
    def policy(self) -> nn.Module:
        """The exploration policy the collector runs (and, in deterministic mode, evaluation)."""
        return self.actor

    @property
    def steers_env(self) -> bool:
        return self.sampler is not None

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        """One training iteration on a collected batch; returns ``loss/...`` metrics. With
        ``tasks``, every env gets a new pending task, in play from its next reset after this
        one (the collector resets the envs whose episode ended in the batch before the batch
        is handed over, so those start one episode later)."""
        metrics = self.rule(batch)
        if self.sampler is not None:
            self._env.set_tasks(self.sampler.sample(self._env.num_envs))
        return metrics

    def checkpoint_state(self) -> dict[str, Any]:
        state = {"modules": self.state_dict(), "optimizers": self.rule.state_dict()}
        if self.sampler is not None:
            state["sampler"] = self.sampler.generator.get_state()
        return state

    def load_checkpoint_state(self, state: dict[str, Any]) -> None:
        self.load_state_dict(state["modules"])
        self.rule.load_state_dict(state["optimizers"])
        if self.sampler is not None:
            self.sampler.generator.set_state(state["sampler"])
