"""Components by ``_target_``: how an agent's replaceable parts are built from the config.

Every part a researcher replaces is a config node with a ``_target_`` (the project's factory by
default): the agent (``agent._target_``), and inside it the critic network (``agent.critic``),
the actor's trunk and heads (``agent.actor.trunk``, ``agent.actor.heads.continuous|categorical``),
the update rule (``agent.loss``: CADRL's rule, or the off-policy agents' TorchRL loss), the
exploration modules (``agent.exploration``, P-DQN's
``agent.parameter_noise``) and the target-network updater (``agent.target``). The env
(``env._target_``) and the evaluated policy (``policy._target_``) are nodes of their own.

A node inside the agent is a *component*: the agent calls it with what only the agent knows
(sizes, specs; ``docs/extending.md`` lists them per component), the node's own keys being the
rest of the arguments. Hydra would instantiate such a node when it instantiates the agent, with
none of those arguments, so :func:`make_agent` marks the outermost nested ``_target_`` nodes
``_partial_: true``: a user's node needs its ``_target_`` and its own arguments only (and
``_partial_: false`` where it should be built as it is).

An agent accepts each component as a callable (the partial Hydra makes of the node) or, as
configs written before the components were nodes did, a dict of the default factory's options
(:func:`build`); that is how older checkpoints resume.
"""

from __future__ import annotations

import copy
import inspect
from collections.abc import Callable, Mapping
from functools import partial
from typing import Any

from hydra._internal.utils import _locate  # what instantiate imports a _target_ with
from hydra.utils import instantiate
from omegaconf import DictConfig, ListConfig, OmegaConf
from omegaconf.errors import MissingMandatoryValue

from uav_torchrl.errors import ConfigError, config_scope


def build(component: Callable[..., Any] | Mapping | None, default: Callable[..., Any],
          field: str, /, **arguments: Any) -> Any:  # fmt: skip
    """``component(**arguments)``; a dict (or None) is taken as ``default``'s options:
    ``default(**component, **arguments)``. A :class:`~uav_torchrl.errors.ConfigError` raised
    inside names its field under ``field`` (the component's config key, e.g. ``critic``).

    Raises:
        ConfigError: ``component`` is neither, or its signature does not take the arguments the
            framework passes (the message names ``<field>._target_`` and the arguments).
    """
    with config_scope(field):
        if component is None or isinstance(component, Mapping):
            return default(**dict(component or {}), **arguments)
    if not callable(component):
        raise ConfigError(field, component, "a node with a _target_ (a class or factory) or "
                          "a dict of the default factory's options",
                          "is not a component")  # fmt: skip
    func, args, keywords = component, (), {}
    if isinstance(component, partial):  # Hydra's partial: check its node's keys too
        func, args, keywords = component.func, component.args, component.keywords
    try:
        signature = inspect.signature(func)
    except (TypeError, ValueError):  # no signature to inspect (a builtin): call it
        signature = None
    if signature is not None:
        try:
            signature.bind(*args, **keywords, **arguments)
        except TypeError as err:  # a misspelt key, or no room for what the framework passes
            raise ConfigError(
                f"{field}._target_", target_name(component),
                f"a class or factory whose node's keys {sorted(keywords)} and the keyword "
                f"arguments {sorted(arguments)} make a valid call (docs/extending.md)",
                f"does not fit ({err})",
            ) from err  # fmt: skip
    try:
        with config_scope(field):
            return component(**arguments)
    except TypeError as err:  # its own check of what it was given (A2CLoss's gamma)
        problem = f"rejects its arguments ({type(err).__name__}: {err})"
        raise ConfigError(f"{field}._target_", target_name(component),
                          "arguments its constructor accepts (docs/extending.md)",
                          problem) from err  # fmt: skip


def target_name(component: Callable[..., Any]) -> str:
    """``module.qualname`` of a component's class or factory (of the partial's function)."""
    func = getattr(component, "func", component)  # a functools.partial
    return f"{getattr(func, '__module__', '?')}.{getattr(func, '__qualname__', func)}"


def check_targets(node: Any, field: str, skip: tuple[str, ...] = ()) -> None:
    """Raises a :class:`ConfigError` naming ``<path>._target_`` for the first ``_target_`` in
    ``node`` (a config, searched depth first; ``skip``: top-level keys left out) that cannot be
    imported, so that a misspelt or missing component is one line before anything is built."""
    if isinstance(node, DictConfig | ListConfig):  # as written: interpolations and ??? as text
        node = OmegaConf.to_container(node, resolve=False)
    if isinstance(node, Mapping):
        target = node.get("_target_")
        if isinstance(target, str) and target != "???":  # a ??? value is make_agent's to name
            try:
                _locate(target)
            except ImportError as err:
                reason = str(err.__cause__ or err).splitlines()[0]  # "No module named 'x'"
                raise ConfigError(f"{field}._target_", target, "an importable class or "
                                  "function (its package on sys.path: python -m puts the working "
                                  "dir there, or pip install it)",
                                  f"cannot be imported ({reason})") from err  # fmt: skip
        children = ((k, v) for k, v in node.items() if k not in skip)
    elif isinstance(node, list | tuple):
        children = ((str(i), v) for i, v in enumerate(node))
    else:
        return
    for key, child in children:
        check_targets(child, f"{field}.{key}")


def with_implied_partials(agent_cfg: DictConfig) -> DictConfig:
    """A copy of ``agent_cfg`` in which the outermost nested nodes with a ``_target_`` (the
    agent's components) are ``_partial_: true``, unless a node says ``_partial_`` itself. The
    nodes inside a component are left as they are: Hydra instantiates them (a component that
    takes an object gets the object)."""
    cfg = OmegaConf.create(OmegaConf.to_container(agent_cfg, resolve=True))

    def mark(node: Any) -> None:
        if isinstance(node, DictConfig):
            if "_target_" in node:
                if "_partial_" not in node:
                    node["_partial_"] = True
                return
            for key in node:
                mark(node[key])
        elif OmegaConf.is_list(node):
            for item in node:
                mark(item)

    for key in cfg:
        mark(cfg[key])
    return cfg


def make_agent(agent_cfg: DictConfig, **arguments: Any) -> Any:
    """The agent of ``agent_cfg`` (its ``_target_`` called with ``arguments``: ``env``,
    ``device``, ...; an argument that names a key of the node replaces it, None leaving that
    component unbuilt), its components built as :func:`with_implied_partials` says; a
    :class:`~uav_torchrl.errors.ConfigError` raised inside names its field under ``agent.``,
    as do a mandatory value left out (``agent=tlcadrl`` without ``agent.init_from``) and a
    ``_target_`` that cannot be imported (:func:`check_targets`)."""
    replaced = tuple(k for k in arguments if k in agent_cfg)  # e.g. loss=None: not built
    check_targets(agent_cfg, "agent", skip=replaced)
    with config_scope("agent"):
        try:
            return instantiate(with_implied_partials(agent_cfg), **arguments)
        except Exception as err:
            missing = _missing(err)
            if missing is None:
                raise
            raise ConfigError(missing.full_key, "???", "a value (this agent needs one)",
                              "is missing") from err  # fmt: skip


def _missing(err: BaseException | None) -> MissingMandatoryValue | None:
    while err is not None:
        if isinstance(err, MissingMandatoryValue):
            return err
        err = err.__cause__
    return None


# The agents whose networks became components, and the components their old configs left out.
_ACTOR_CRITIC_AGENTS = ("uav_torchrl.agents.cadrl.CADRL", "uav_torchrl.agents.mlcadrl.MLCADRL")
_LEGACY_EXPLORATION = {
    "uav_torchrl.agents.dqn.DQN": {"exploration": "egreedy"},
    "uav_torchrl.agents.ddpg.DDPG": {"exploration": "gaussian"},
    "uav_torchrl.agents.pdqn.PDQN": {"exploration": "egreedy", "parameter_noise": "gaussian"},
}


# The off-policy agents' losses before agent.loss was their node: its _target_, and the agent's
# keys that moved into it with the defaults they had.
_LEGACY_LOSS = {
    "uav_torchrl.agents.dqn.DQN": (
        "torchrl.objectives.DQNLoss",
        {"double_dqn": True, "loss_function": "smooth_l1"},
    ),
    "uav_torchrl.agents.ddpg.DDPG": ("torchrl.objectives.DDPGLoss", {"loss_function": "l2"}),
    "uav_torchrl.agents.pdqn.PDQN": (
        "uav_torchrl.objectives.pdqn.PDQNLoss",
        {"loss_function": "smooth_l1"},
    ),
}


def upgraded(agent: dict[str, Any]) -> dict[str, Any]:
    """An agent config written before its networks and exploration were components (a
    checkpoint's), in today's form, building the same modules: ``actor.trunk_cells`` and
    ``actor.activation`` become the ``actor.trunk`` node, ``actor.scale`` / ``init_scale`` the
    ``actor.heads`` nodes, ``critic: {cells}`` a ``make_critic`` node, an exploration dict
    gets its default ``_target_``, and an off-policy agent without an ``agent.loss`` node gets
    its loss's (``double_dqn``, ``loss_function`` moving into it). A config in today's form is
    returned as it is (a copy), so a resumed run compares with, and rebuilds from, what a new
    one composes."""
    agent = copy.deepcopy(agent)
    actor, critic = agent.get("actor"), agent.get("critic")
    if agent.get("_target_") in _ACTOR_CRITIC_AGENTS and isinstance(actor, dict):
        if "trunk" not in actor:
            actor["trunk"] = {"_target_": "uav_torchrl.modules.make_trunk",
                              "cells": actor.pop("trunk_cells", [256, 256, 256]),
                              "activation": actor.pop("activation", "relu")}  # fmt: skip
        if "heads" not in actor:
            continuous = {"_target_": "uav_torchrl.modules.GaussianParams",
                          "scale": actor.pop("scale", "param"),
                          "init_scale": actor.pop("init_scale", 1.0)}  # fmt: skip
            categorical = {"_target_": "uav_torchrl.modules.make_logits"}
            actor["heads"] = {"continuous": continuous, "categorical": categorical}
        if isinstance(critic, dict) and "_target_" not in critic:
            agent["critic"] = {"_target_": "uav_torchrl.modules.make_critic",
                               "cells": critic.get("cells", [256, 256]),
                               "activation": critic.get("activation", "relu")}  # fmt: skip
    for key, target in _LEGACY_EXPLORATION.get(agent.get("_target_"), {}).items():
        node = agent.get(key)
        if isinstance(node, dict) and "_target_" not in node:
            agent[key] = {"_target_": f"uav_torchrl.agents.offpolicy.{target}", **node}
    loss = _LEGACY_LOSS.get(agent.get("_target_"))
    if loss is not None and "loss" not in agent:  # its keys (and their old defaults) move in
        target, keys = loss
        agent["loss"] = {"_target_": target, **{k: agent.pop(k, v) for k, v in keys.items()}}
    _upgrade_update_rule(agent)
    return agent


# CADRL's update rules before agent.loss was a LossModule and agent.optim its optimisation.
_LEGACY_RULES = ("uav_torchrl.agents.cadrl.TRPOUpdate", "uav_torchrl.agents.cadrl.PPOUpdate")


def _upgrade_update_rule(agent: dict[str, Any]) -> None:
    """``agent.loss`` of CADRL's former ``TRPOUpdate`` / ``PPOUpdate`` as today's
    ``TRPOLoss`` / ``ClipPPOLoss`` node and the ``agent.optim`` node of the same optimisation
    (what ``agent/loss=trpo|ppo`` composes today, with the run's values)."""
    loss = agent.get("loss")
    if not isinstance(loss, dict) or loss.get("_target_") not in _LEGACY_RULES:
        return
    loss = {k: v for k, v in loss.items() if k != "_partial_"}
    minibatch_size = loss.pop("minibatch_size", 64)
    if loss.pop("_target_") == _LEGACY_RULES[0]:
        optimizer = {"_target_": "torch.optim.Adam", "lr": loss.pop("critic_lr", 1e-3),
                     "fused": True}  # fmt: skip
        epochs, grad_norm = loss.pop("critic_epochs", 5), None
        agent["loss"] = {"_target_": "uav_torchrl.objectives.TRPOLoss", **loss}
    else:
        optimizer = {"_target_": "torch.optim.Adam", "lr": loss.pop("lr", 3e-4)}
        epochs, grad_norm = loss.pop("epochs", 10), loss.pop("max_grad_norm", 0.5)
        entropy = loss.pop("entropy_coef", 0.0)
        agent["loss"] = {
            "_target_": "torchrl.objectives.ClipPPOLoss",
            "clip_epsilon": loss.pop("clip_epsilon", 0.2), "entropy_bonus": entropy > 0,
            "entropy_coeff": entropy if entropy > 0 else 0.01,  # TorchRL's, unused without it
            "critic_coeff": loss.pop("critic_coef", 0.5), "loss_critic_type": "smooth_l1",
            "normalize_advantage": loss.pop("normalize_advantage", True),
        }  # fmt: skip
    agent["optim"] = {"optimizer": optimizer, "epochs": epochs, "minibatch_size": minibatch_size,
                      "max_grad_norm": grad_norm}  # fmt: skip
