"""Errors that tell a user what to fix, and the exit statuses of the entry points.

A :class:`ConfigError` names the config field (``max_kl=-1 out of range: allowed (0, inf)``);
:func:`config_scope` prefixes the field with where it sits in the composed config, so the
message the entry point prints is the override to fix (``agent.loss.max_kl=-1 ...``).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

# Exit statuses of the entry points (README "Exit statuses").
EXIT_OK = 0
EXIT_BAD_INPUT = 2  # a config value, an override, a checkpoint or a run dir: one line says which
EXIT_DIVERGED = 3  # training turned non-finite; the last good checkpoint is kept
EXIT_WORKER_LOST = 4  # a collector's worker died (killed, out of memory, node lost): checkpointed
EXIT_SIGNAL_BASE = 128  # + the signal number (130 SIGINT, 143 SIGTERM): stopped, resumable


# Sections of the entry points' configs that an error raised deep inside may name by their full
# path (an agent naming the trainer's num_envs): ConfigError.within does not prefix them.
TOP_LEVEL = ("trainer", "env", "logger", "eval", "meta_test", "task_change")


class ConfigError(ValueError):
    """A config value out of range or of the wrong type.

    Args:
        field: the field's name where the error is raised (``"max_kl"``).
        value: the value given.
        allowed: what would be accepted (``"(0, inf)"``, ``"a list of positive ints"``).
        problem: what is wrong with it.
    """

    def __init__(self, field: str, value: Any, allowed: str, problem: str = "out of range"):
        self.field, self.value, self.allowed, self.problem = field, value, allowed, problem
        super().__init__(f"{field}={value!r} {problem}: allowed {allowed}")

    def within(self, prefix: str) -> ConfigError:
        """The same error with the field's config path prefixed (``loss.max_kl``); a field that
        already names a top-level section (``trainer.num_envs``, raised by an agent about the
        trainer it runs in) is left as it is."""
        absolute = self.field.split(".", 1)[0] in TOP_LEVEL and "." in self.field
        field = self.field if absolute else f"{prefix}.{self.field}"
        err = ConfigError(field, self.value, self.allowed, self.problem)
        err.__cause__ = self.__cause__
        return err


class RunDirError(ValueError):
    """A run dir that holds a run which this command would replace (``existing=``)."""


class TrainingDivergedError(RuntimeError):
    """The policy's parameters or a loss turned NaN or infinite during training."""


class WorkerLostError(RuntimeError):
    """A worker of a multi-process collector died mid-run (killed, out of memory, its node
    lost); the run stopped with a checkpoint of its last complete iteration."""


def exit_status(err: BaseException) -> int:
    """The entry points' exit status of an error :func:`user_error` found."""
    if isinstance(err, TrainingDivergedError):
        return EXIT_DIVERGED
    if isinstance(err, WorkerLostError):
        return EXIT_WORKER_LOST
    return EXIT_BAD_INPUT


class ComponentError(ValueError):
    """A user's component whose outputs the framework cannot use (a loss term that is not a
    scalar or carries no gradient, an update that changed no parameter, a metric that is not a
    number): the message names the component's ``_target_`` and the key."""


def user_error(err: BaseException) -> BaseException | None:
    """The error a user can fix behind ``err`` (a :class:`ConfigError`, another
    ``ValueError``, a missing file), looking through the wrappers Hydra's ``instantiate`` adds;
    None for anything else (a bug, whose traceback matters)."""
    seen: BaseException | None = err
    while seen is not None:
        if isinstance(seen, ValueError | FileNotFoundError | TrainingDivergedError
                      | WorkerLostError):  # fmt: skip
            return seen
        if type(seen).__name__ != "InstantiationException":
            return None
        seen = seen.__cause__
    return None


@contextmanager
def config_scope(prefix: str) -> Iterator[None]:
    """Prefixes the field of a :class:`ConfigError` raised inside (also through Hydra's
    ``InstantiationException``) with ``prefix``."""
    try:
        yield
    except Exception as err:
        found = user_error(err)
        if isinstance(found, ConfigError):
            raise found.within(prefix) from err
        raise


def check_number(field: str, value: Any, low: float = -math.inf, high: float = math.inf, *,
                 low_open: bool = False, high_open: bool = False,
                 integer: bool = False) -> None:  # fmt: skip
    """Raises a :class:`ConfigError` unless ``value`` is a (finite, for closed bounds) number
    in the interval; ``integer`` asks for an int. The message says whether the type or the
    value is wrong (``seed='abc' is not an int``, ``max_kl=-1 out of range``)."""
    kind = int if integer else (int, float)
    typed = isinstance(value, kind) and not isinstance(value, bool)
    ok = (
        typed
        and (value > low if low_open else value >= low)
        and (value < high if high_open else value <= high)
    )  # False for NaN too
    if not ok:
        lo = "(" if low_open or math.isinf(low) else "["
        hi = ")" if high_open or math.isinf(high) else "]"
        what = "an int" if integer else "a number"
        problem = "out of range" if typed else f"is not {what}"
        raise ConfigError(field, value, f"{what} in {lo}{_bound(low)}, {_bound(high)}{hi}", problem)


def _bound(x: float) -> str:
    """A bound as written: integers exactly (``99999999``, not ``1e+08``), others by ``:g``."""
    return str(int(x)) if isinstance(x, int) or (math.isfinite(x) and x == int(x)) else f"{x:g}"


def check_choice(field: str, value: Any, choices: tuple | list) -> None:
    """Raises a :class:`ConfigError` unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise ConfigError(field, value, f"one of {list(choices)}", "is unknown")


def check_bool(field: str, value: Any) -> None:
    """Raises a :class:`ConfigError` unless ``value`` is ``True`` or ``False``."""
    if not isinstance(value, bool):
        raise ConfigError(field, value, "true or false", "is not a boolean")


def check_widths(field: str, value: Any) -> list[int]:
    """A list of positive ints (layer widths), or a :class:`ConfigError`."""
    if isinstance(value, str) or not hasattr(value, "__iter__"):
        raise ConfigError(field, value, "a list of positive ints, e.g. [256, 256]", "is invalid")
    widths = list(value)
    if not widths or not all(isinstance(w, int) and not isinstance(w, bool) and w > 0
                             for w in widths):  # fmt: skip
        raise ConfigError(field, value, "a list of positive ints, e.g. [256, 256]", "is invalid")
    return widths
