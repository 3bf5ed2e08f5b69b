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

from hydra.utils import get_object, instantiate
from omegaconf import DictConfig, OmegaConf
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
                f"{field}._target_", _target_name(component),
                f"a class or factory whose node's keys {sorted(keywords)} and the keyword "
                f"arguments {sorted(arguments)} make a valid call (docs/extending.md)",
                f"does not fit ({err})",
            ) from err  # fmt: skip
    with config_scope(field):
        return component(**arguments)


def _target_name(component: Callable[..., Any]) -> str:
    func = getattr(component, "func", component)  # a functools.partial
    return f"{getattr(func, '__module__', '?')}.{getattr(func, '__qualname__', func)}"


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


def check_targets(node: Any, field: str) -> None:
    """Raises a :class:`~uav_torchrl.errors.ConfigError` naming ``<field>.<path>._target_`` for
    the first ``_target_`` under ``node`` that cannot be imported (Hydra's own error is several
    lines and names the key within the node it was building)."""
    if isinstance(node, DictConfig):
        target = node.get("_target_")
        if isinstance(target, str):
            try:
                get_object(target)
            except ImportError as err:
                reason = str(err.__cause__ or err).splitlines()[-1]
                raise ConfigError(f"{field}._target_", target, "an importable class or "
                                  "function (its package installed or on sys.path)",
                                  f"cannot be imported ({reason})") from err  # fmt: skip
    if isinstance(node, DictConfig) or OmegaConf.is_list(node):
        keys = node.keys() if isinstance(node, DictConfig) else range(len(node))
        for key in keys:
            if not OmegaConf.is_missing(node, key):  # a ??? value is make_agent's to name
                check_targets(node[key], f"{field}.{key}")


def make_agent(agent_cfg: DictConfig, **arguments: Any) -> Any:
    """The agent of ``agent_cfg`` (its ``_target_`` called with ``arguments``: ``env``,
    ``device``, ...), its components built as :func:`with_implied_partials` says; a
    :class:`~uav_torchrl.errors.ConfigError` raised inside names its field under ``agent.``,
    as do a mandatory value left out (``agent=tlcadrl`` without ``agent.init_from``) and a
    ``_target_`` that cannot be imported (:func:`check_targets`)."""
    check_targets(agent_cfg, "agent")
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
    return agent
