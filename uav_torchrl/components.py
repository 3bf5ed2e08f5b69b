"""Components by ``_target_``: how an agent's replaceable parts are built from the config.

Every part a researcher replaces is a config node with a ``_target_`` (the project's factory by
default): the agent (``agent._target_``), and inside it the critic network (``agent.critic``),
the actor's trunk and heads (``agent.actor.trunk``, ``agent.actor.heads.continuous|categorical``),
the update rule (``agent.loss``), the exploration modules (``agent.exploration``, P-DQN's
``agent.parameter_noise``) and the target-network updater (``agent.target``). The env
(``env._target_``) and the evaluated policy (``policy._target_``) are nodes of their own.

A node inside the agent is a *component*: the agent calls it with what only the agent knows
(sizes, specs; ``docs/extending.md`` lists them per component), the node's own keys being the
rest of the arguments. Hydra would instantiate such a node when it instantiates the agent, with
none of those arguments, so :func:`make_agent` marks every nested ``_target_`` node
``_partial_: true``: a user's node needs its ``_target_`` and its own arguments only.

An agent accepts each component as a callable (the partial Hydra makes of the node) or, as
configs written before the components were nodes did, a dict of the default factory's options
(:func:`build`); that is how older checkpoints resume.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from typing import Any

from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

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
    try:
        inspect.signature(component).bind(**arguments)
    except TypeError as err:  # its signature does not take what the framework passes
        raise ConfigError(
            f"{field}._target_", _target_name(component),
            f"a class or factory whose node's keys and the keyword arguments {sorted(arguments)} "
            "make a valid call (docs/extending.md)", f"does not fit ({err})",
        ) from err  # fmt: skip
    except ValueError:  # no signature to inspect (a builtin): call it
        pass
    with config_scope(field):
        return component(**arguments)


def _target_name(component: Callable[..., Any]) -> str:
    func = getattr(component, "func", component)  # a functools.partial
    return f"{getattr(func, '__module__', '?')}.{getattr(func, '__qualname__', func)}"


def with_implied_partials(agent_cfg: DictConfig) -> DictConfig:
    """A copy of ``agent_cfg`` in which every nested node with a ``_target_`` is
    ``_partial_: true`` (the agent calls its components with their arguments), unless the node
    says ``_partial_`` itself."""
    cfg = OmegaConf.create(OmegaConf.to_container(agent_cfg, resolve=True))

    def mark(node: Any, nested: bool) -> None:
        if isinstance(node, DictConfig):
            if nested and "_target_" in node and "_partial_" not in node:
                node["_partial_"] = True
            for key in node:
                mark(node[key], True)
        elif OmegaConf.is_list(node):
            for item in node:
                mark(item, True)

    mark(cfg, False)
    return cfg


def make_agent(agent_cfg: DictConfig, **arguments: Any) -> Any:
    """The agent of ``agent_cfg`` (its ``_target_`` called with ``arguments``: ``env``,
    ``device``, ...), its components built as :func:`with_implied_partials` says; a
    :class:`~uav_torchrl.errors.ConfigError` raised inside names its field under ``agent.``."""
    with config_scope("agent"):
        return instantiate(with_implied_partials(agent_cfg), **arguments)
