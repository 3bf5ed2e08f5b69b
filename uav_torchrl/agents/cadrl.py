"""CADRL (paper IV-B.1, SPEC 4): the spec-driven hybrid actor, a critic, GAE, and an update rule.

The update is any TorchRL ``LossModule``, the ``agent/loss`` config choice (``trpo``: the paper's
TRPO, :class:`~uav_torchrl.objectives.TRPOLoss`; ``ppo``, ``kl_ppo``, ``a2c``, ``reinforce``:
TorchRL's), optimised as ``agent/optim`` says (:class:`~uav_torchrl.agents.update.LossUpdate`),
so a loss swaps from the command line.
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

from uav_torchrl.agents.base import Agent
from uav_torchrl.agents.update import LossUpdate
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
from uav_torchrl.training.checkpoint import CheckpointError, load_checkpoint
from uav_torchrl.training.resume import checkpoint_path


class CADRL(Agent):
    """The compound-action agent: actor (shared trunk, one head per action leaf), critic and an
    update rule (:class:`~uav_torchrl.agents.update.LossUpdate`) of the loss ``loss``.

    Args:
        env: the training env (its action and observation specs shape the networks).
        loss: the ``agent.loss`` component: a TorchRL ``LossModule`` class or factory, called
            with the actor and critic (docs/extending.md); None builds no update rule (an
            agent for evaluation: a checkpoint's policy needs no loss).
        optim: options of :class:`~uav_torchrl.agents.update.LossUpdate`'s optimisation
            (``optimizer``, ``epochs``, ``minibatch_size``, ``max_grad_norm``; ``agent.optim``).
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
        value_estimator: the advantage estimator, a key of
            :data:`~uav_torchrl.agents.update.ESTIMATORS` (``gae``, ``td_lambda``, ``td0``,
            ``td1``: TorchRL's), with ``gamma`` and ``lmbda``.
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

    training_only = ("loss", "optim")

    def __init__(
        self, env: EnvBase, loss: Callable[..., Any] | None, actor: dict | None = None,
        critic: dict | None = None, gamma: float = 0.99, lmbda: float = 0.95,
        tasks: dict | None = None, init_from: str | None = None,
        warm_start: dict | None = None, optim: dict | None = None,
        value_estimator: str = "gae", device: str | torch.device = "cpu",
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
        self.rule = None if loss is None else LossUpdate(
            loss, self.actor, self.critic, gamma=gamma, lmbda=lmbda,
            value_estimator=value_estimator, **dict(optim or {}),
        )  # fmt: skip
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
        if self.rule is None:
            raise RuntimeError("this CADRL was built without a loss (for evaluation)")
        metrics = self.rule(batch)
        if self.sampler is not None:
            self._env.set_tasks(self.sampler.sample(self._env.num_envs))
        return metrics

    def checkpoint_state(self) -> dict[str, Any]:
        rule = {} if self.rule is None else self.rule.state_dict()
        state = {"modules": self.state_dict(), "optimizers": rule}
        if self.sampler is not None:
            state["sampler"] = self.sampler.generator.get_state()
        return state

    def load_checkpoint_state(self, state: dict[str, Any]) -> None:
        self.load_state_dict(state["modules"])
        if self.rule is not None:
            self.rule.load_state_dict(state["optimizers"])
        if self.sampler is not None:
            self.sampler.generator.set_state(state["sampler"])
