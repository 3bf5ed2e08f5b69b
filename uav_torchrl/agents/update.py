"""CADRL's update rule: any TorchRL ``LossModule`` (``agent.loss``, by ``_target_``), built on the
agent's actor and critic and optimised as ``agent.optim`` says.

The rule reads what the loss provides, not its name:

- every loss builds with the actor and critic under the names its signature uses
  (``actor_network``/``critic_network``, TorchRL's; else ``actor``/``policy``...), and gets its
  advantages from ``agent.value_estimator`` (GAE by default) with the agent's ``gamma`` and
  ``lmbda``: its own ``make_value_estimator`` where it has one, else TorchRL's estimator on the
  agent's critic, which writes ``advantage`` and ``value_target`` into the batch;
- a loss with an ``update_actor(batch)`` method steps its actor itself (TRPO's natural-gradient
  step with a line search, :class:`~uav_torchrl.objectives.TRPOLoss`): once a batch, then the
  critic is regressed on ``value_target`` by ``agent.optim`` (:func:`fit_critic`);
- any other loss is a gradient loss: ``agent.optim.epochs`` passes over the batch (GAE recomputed
  before each, with the critic as it stands), one step of ``agent.optim.optimizer`` per
  minibatch on the sum of its ``loss_*`` terms, the gradient's norm clipped to
  ``agent.optim.max_grad_norm``; a loss with an ``update_adaptive_parameters(last_epoch)``
  method then gets, once an iteration, the mean of each of its outputs over the last epoch's
  minibatches (KL-penalty PPO's ``beta`` is adapted there: objectives/compat.py, 5).

The loss's ``loss_*`` terms are logged as ``loss/<name>`` (``loss_objective`` ->
``loss/objective``) and every other tensor output as ``loss/<key>`` (its mean when it has more
than one element), averaged over the iteration's steps. A ``loss_*`` term that is not a
scalar, carries no gradient or is not finite, or an iteration after which no parameter of the
actor or critic has changed, stops the run with one line naming the loss's ``_target_`` and
the key (:class:`~uav_torchrl.errors.ComponentError`, or
:class:`~uav_torchrl.errors.TrainingDivergedError` for a non-finite term).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from functools import partial
from typing import Any

import torch
from tensordict import TensorDictBase
from torch import Tensor, nn
from torchrl.objectives import LossModule, ValueEstimators
from torchrl.objectives.value import GAE, TD0Estimator, TD1Estimator, TDLambdaEstimator

from uav_torchrl.components import build, target_name
from uav_torchrl.errors import (
    ComponentError,
    ConfigError,
    TrainingDivergedError,
    check_choice,
    check_number,
)
from uav_torchrl.objectives import fit_critic
from uav_torchrl.objectives.compat import with_workarounds

# agent.value_estimator: TorchRL's estimator, its class, and the agent's values it takes
ESTIMATORS = {
    "gae": (ValueEstimators.GAE, GAE, ("gamma", "lmbda")),
    "td_lambda": (ValueEstimators.TDLambda, TDLambdaEstimator, ("gamma", "lmbda")),
    "td0": (ValueEstimators.TD0, TD0Estimator, ("gamma",)),
    "td1": (ValueEstimators.TD1, TD1Estimator, ("gamma",)),
}
# The names a loss's signature may give the actor and the critic, TorchRL's first.
ACTOR_NAMES = ("actor_network", "actor", "policy_network", "policy")
CRITIC_NAMES = ("critic_network", "value_network", "critic")
FIELD = "agent.loss"  # the loss's config node, as the messages of a running update name it


class LossUpdate:
    """One iteration of a TorchRL loss on an on-policy batch ``[B, T]`` (see the module).

    Args:
        loss: the ``agent.loss`` component: a ``LossModule`` class or factory (a partial of
            its node's keys), called with the actor and critic.
        actor, critic: the agent's modules (the critic a ``ValueOperator``).
        gamma, lmbda: the value estimator's discount and lambda.
        value_estimator: a key of :data:`ESTIMATORS`.
        optimizer: ``agent.optim.optimizer``, called with the parameters it steps (the loss's,
            or the critic's for a loss that steps its actor itself); None: ``torch.optim.Adam``.
        epochs: passes over the batch an iteration (a gradient loss).
        minibatch_size: frames a step; None: the whole batch.
        max_grad_norm: the gradient's norm is clipped to it; None: no clipping.
    """

    def __init__(
        self, loss: Callable[..., Any], actor: nn.Module, critic: nn.Module, *, gamma: float,
        lmbda: float, value_estimator: str = "gae", optimizer: Callable[..., Any] | None = None,
        epochs: int = 1, minibatch_size: int | None = None, max_grad_norm: float | None = None,
    ) -> None:  # fmt: skip
        check_choice("value_estimator", value_estimator, tuple(ESTIMATORS))
        check_number("optim.epochs", epochs, 1, integer=True)
        if minibatch_size is not None:
            check_number("optim.minibatch_size", minibatch_size, 1, integer=True)
        if max_grad_norm is not None:
            check_number("optim.max_grad_norm", max_grad_norm, 0.0, low_open=True, high_open=True)
        self.name = target_name(loss)
        self.loss = with_workarounds(self._build(loss, actor, critic))
        self._make_estimator(value_estimator, critic, gamma=gamma, lmbda=lmbda)
        self.critic = critic
        self.own_actor_step = callable(getattr(self.loss, "update_actor", None))
        if self.own_actor_step and max_grad_norm is not None:
            raise ConfigError("optim.max_grad_norm", max_grad_norm, f"null with {self.name}: it "
                              "steps its actor itself, and the critic's regression clips "
                              "nothing")  # fmt: skip
        self.params = list(critic.parameters() if self.own_actor_step else self.loss.parameters())
        self.optimizer = build(optimizer, torch.optim.Adam, "optim.optimizer", params=self.params)
        self.epochs, self.minibatch_size, self.max_grad_norm = epochs, minibatch_size, max_grad_norm
        self.watched = [p for p in (*actor.parameters(), *critic.parameters()) if p.requires_grad]

    def _build(self, loss: Callable[..., Any], actor: nn.Module, critic: nn.Module) -> LossModule:
        built = build(loss, _no_default, "loss", **_network_arguments(loss, actor, critic))
        if not isinstance(built, LossModule):
            raise ConfigError("loss._target_", self.name, "a torchrl.objectives.LossModule "
                              "(a class or a factory returning one)",
                              f"built a {type(built).__name__}")  # fmt: skip
        return built

    def _make_estimator(self, value_estimator: str, critic: nn.Module, **agent: float) -> None:
        kind, estimator, takes = ESTIMATORS[value_estimator]
        values = {k: v for k, v in agent.items() if k in takes}
        if type(self.loss).make_value_estimator is LossModule.make_value_estimator:
            self.loss.make_value_estimator(estimator(**values, value_network=critic))
            return
        try:
            self.loss.make_value_estimator(kind, **values)
        except NotImplementedError as err:
            raise ConfigError("value_estimator", value_estimator, f"one {self.name} supports",
                              "is not supported by the loss") from err  # fmt: skip

    def __call__(self, batch: TensorDictBase) -> dict[str, float]:
        before = [p.detach().clone() for p in self.watched]
        metrics = self._own_actor_step(batch) if self.own_actor_step else self._steps(batch)
        if all(torch.equal(b, p) for b, p in zip(before, self.watched, strict=True)):
            what = ("its update_actor and the critic's regression changed nothing"
                    if self.own_actor_step else "the gradients of its loss_* terms are all zero, "
                    "or agent.optim's optimizer stepped nothing")  # fmt: skip
            raise ComponentError(f"{FIELD}._target_={self.name}: no parameter of the actor "
                                 f"or critic changed in an iteration: {what}")  # fmt: skip
        return metrics

    def _own_actor_step(self, batch: TensorDictBase) -> dict[str, float]:
        """The loss's own actor step on the whole batch, then the critic's regression."""
        with torch.no_grad():
            self.loss.value_estimator(batch)
        flat = batch.reshape(-1)
        info = self.loss.update_actor(flat)
        metrics = {f"loss/{k}": self._number("update_actor", k, v) for k, v in info.items()}
        metrics.update(self.regress_critic(flat))
        return metrics

    def regress_critic(self, flat: TensorDictBase) -> dict[str, float]:
        """The critic regressed on the ``value_target`` of ``flat`` (``[N]``, the estimator's
        output) by ``agent.optim`` (:func:`fit_critic`)."""
        (key,) = self.critic.in_keys
        target = getattr(self.loss.tensor_keys, "value_target", "value_target")
        size = self.minibatch_size or flat.numel()
        return fit_critic(
            self.critic.module, self.optimizer, flat.get(key), flat.get(target).reshape(-1, 1),
            self.epochs, size, getattr(self.loss, "critic_coef", 1.0),
        )  # fmt: skip

    def _steps(self, batch: TensorDictBase) -> dict[str, float]:
        """``epochs`` passes of minibatch steps on the sum of the ``loss_*`` terms."""
        sums: dict[str, float] = {}
        count = 0
        for _ in range(self.epochs):
            with torch.no_grad():
                self.loss.value_estimator(batch)
            flat = batch.reshape(-1)
            size = self.minibatch_size or flat.numel()
            epoch: dict[str, float] = {}
            steps = torch.randperm(flat.numel(), device=flat.device).split(size)
            for idx in steps:
                out = self.loss(flat[idx])
                total = self._total(out)
                self.optimizer.zero_grad(set_to_none=True)
                total.backward()
                if self.max_grad_norm is not None:
                    torch.nn.utils.clip_grad_norm_(self.params, self.max_grad_norm)
                self.optimizer.step()
                for k, v in out.items():
                    if isinstance(v, Tensor):
                        value = float(v.detach().float().mean())
                        sums[k] = sums.get(k, 0.0) + value
                        epoch[k] = epoch.get(k, 0.0) + value
                count += 1
        adapt = getattr(self.loss, "update_adaptive_parameters", None)
        if callable(adapt):
            adapt({k: v / len(steps) for k, v in epoch.items()})
        return {f"loss/{k.removeprefix('loss_')}": v / count for k, v in sums.items()}

    def _total(self, out: Mapping[str, Any]) -> Tensor:
        """The sum of the ``loss_*`` terms, each checked to be a finite scalar."""
        terms = {k: v for k, v in out.items() if k.startswith("loss_")}
        if not terms:
            raise ComponentError(f"{FIELD}._target_={self.name} gave no loss_* term (its "
                                 f"outputs: {sorted(out.keys())}): the framework steps their "
                                 "sum")  # fmt: skip
        for k, v in terms.items():
            self._number("forward", k, v)
        total = sum(terms.values())
        if not total.requires_grad:
            raise ComponentError(f"{FIELD}._target_={self.name}: its loss_* terms "
                                 f"{sorted(terms)} have no gradient (computed without one, or "
                                 "detached)")  # fmt: skip
        return total

    def _number(self, method: str, key: str, value: Any) -> float:
        """``value`` as a float, if it is a finite scalar; else the error that names it."""
        shape = list(value.shape) if isinstance(value, Tensor) else type(value).__name__
        if not isinstance(value, Tensor) or value.numel() != 1:
            raise ComponentError(f"{FIELD}._target_={self.name} gave {key} of shape "
                                 f"{shape}: every loss_* term must be a scalar (in its "
                                 f"{method}: reduce it, e.g. .mean())")  # fmt: skip
        number = float(value.detach())
        if not torch.isfinite(value.detach()).all():
            raise TrainingDivergedError(f"{FIELD}._target_={self.name} gave {key}={number}")
        return number

    def state_dict(self) -> dict[str, Any]:
        """The optimiser's state and the loss's own buffers (e.g. ``KLPENPPOLoss``'s adaptive
        ``beta``); the networks are the agent's."""
        buffers = {k: v for k, v in self.loss.named_buffers(recurse=False)}
        return {"optimizer": self.optimizer.state_dict(), "loss": buffers}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        # "critic_optimizer": a checkpoint of the TRPO rule before any loss went through here
        self.optimizer.load_state_dict(state.get("optimizer", state.get("critic_optimizer")))
        self.loss.load_state_dict(state.get("loss", {}), strict=False)


def _network_arguments(loss: Callable[..., Any], actor: nn.Module,
                       critic: nn.Module) -> dict[str, nn.Module]:  # fmt: skip
    """``{actor name: actor, critic name: critic}`` under the names the loss's signature uses
    (TorchRL's ``actor_network``, ``critic_network`` when it takes any keyword); no critic for
    a loss that takes none."""
    func = loss.func if isinstance(loss, partial) else loss
    try:
        parameters = inspect.signature(func).parameters
    except (TypeError, ValueError):  # no signature to read: TorchRL's names
        parameters = {}
    named = [n for n in parameters if parameters[n].kind is not inspect.Parameter.VAR_KEYWORD]
    actor_name = next((n for n in ACTOR_NAMES if n in named), None)
    critic_name = next((n for n in CRITIC_NAMES if n in named), None)
    if actor_name is None and critic_name is None:
        return {"actor_network": actor, "critic_network": critic}
    out = {actor_name or "actor_network": actor}
    if critic_name is not None:
        out[critic_name] = critic
    return out


def _no_default(**_: Any) -> None:
    raise ConfigError("loss", None, "a node with a _target_ (a LossModule)", "is missing")
