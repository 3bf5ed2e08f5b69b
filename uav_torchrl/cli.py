"""What the Hydra entry points (``train``, ``evaluate``, ``meta_test``, ``plot_episode``) share:
the packaged config dir, the config resolvers their run dirs and help pages use, and
:func:`entry_point`, which turns a user's mistake into one line and an exit status
(``errors.EXIT_*``). Hydra's own errors (an unknown key or group option, an override it cannot
parse) get the same one line and exit status once this module is imported.

Resolvers (registered on import, before Hydra composes a config):

- ``${uav_run_dir:RESUME,DEFAULT}``: the resumed run's dir, else ``DEFAULT`` (a resumed run
  writes into its own dir, not into a new empty one).
- ``${uav_output_subdir:RESUME}``: ``.hydra``, or none when the train run keeps the config its
  run dir was started with: when resuming, and when the run dir holds a run that
  ``existing=`` refuses, keeps or resumes (so a refused command changes none of its files).
- ``${uav_flat:TEXT}``: ``TEXT`` with ``/`` as ``-`` (a multirun job over ``agent/loss=ppo``
  gets one flat folder).
- ``${uav_dirname_excludes:KEY,...}``: the override keys a multirun job's folder name leaves
  out (the study, the budget, the keys that do not change what is learned, and ``KEY``...:
  :func:`uav_torchrl.training.run_names.dirname_excludes`).
- ``${uav_groups:NAME,...}``: the options of config groups with their one-line summaries, for
  ``--help``; a primary config's name (``config``, ``evaluate``) stands for every group its
  defaults list names, each with the groups in its folder (``agent/loss``, ...), and the
  launchers and sweepers Hydra can load; the options of the user's config dirs
  (``hydra.searchpath``) are listed with the package's.
- ``${uav_config:}``: the composed config (without ``hydra``) as ``key=value`` lines, one line
  (wrapped) per config node, for ``--help``.
- ``${uav_mul:A,B,...}``, ``${uav_sum:A,B,...}``: products and sums of ints (an agent's budget
  in its own units, e.g. meta-iterations, as trainer frames).
"""

from __future__ import annotations

import difflib
import functools
import importlib.resources
import logging
import os
import shutil
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from uav_torchrl.errors import EXIT_BAD_INPUT, ConfigError, check_number, exit_status, user_error
from uav_torchrl.training.run_names import dirname_excludes

CONF_DIR = Path(__file__).resolve().parent / "conf"
log = logging.getLogger("uav_torchrl")
# What a run dir holds before the run has produced anything: a failed start removes such a dir.
_START_ONLY = {".hydra", "wandb", "csv", "tensorboard"}
# Hydra's groups a user picks (the others are its internals, or set once in the configs).
HYDRA_GROUPS = ("hydra/launcher", "hydra/sweeper")
HINT = "(set HYDRA_FULL_ERROR=1 for the traceback)"
HELP_WIDTH = 100


# -- --help ---------------------------------------------------------------------------------------
def config_dirs() -> list[Path]:
    """The config dirs Hydra searches: :data:`CONF_DIR`, then those of the running app's
    ``hydra.searchpath`` (``file://`` paths, relative to the working dir, and ``pkg://``
    packages), so that ``--help`` lists a user's own options too."""
    from hydra.core.hydra_config import HydraConfig

    dirs = [CONF_DIR]
    for entry in HydraConfig.get().searchpath if HydraConfig.initialized() else []:
        scheme, _, where = str(entry).partition("://")
        if scheme == "file":
            found = Path(where)
        elif scheme == "pkg":
            try:
                found = Path(str(importlib.resources.files(where.replace("/", "."))))
            except (ImportError, TypeError):  # not an importable package: Hydra says so
                continue
        else:
            continue
        if found.is_dir() and found.resolve() not in [d.resolve() for d in dirs]:
            dirs.append(found)
    return dirs


def group_options(group: str) -> list[tuple[str, str]]:
    """``(option, summary)`` of a config group: its options in every config dir
    (:func:`config_dirs`; for ``hydra/*``, every one Hydra can load, installed plugins'
    included) and the first comment line of their YAML files (the first dir's that has it; a
    ``# @package`` line is not one)."""
    folders = [d / group for d in config_dirs()]
    names = {p.stem for folder in folders for p in folder.glob("*.yaml")}
    if group.startswith("hydra/"):
        names |= set(_hydra_options(group))
    if not names:
        raise ValueError(f"config group {group!r} does not exist under {CONF_DIR}")
    out = []
    for name in sorted(names):
        path = next((f / f"{name}.yaml" for f in folders if (f / f"{name}.yaml").is_file()), None)
        lines = path.read_text().splitlines() if path is not None else []
        lines = lines[1:] if lines and lines[0].startswith("# @package") else lines
        first = lines[0] if lines else ""
        out.append((name, first.removeprefix("#").strip() if first.startswith("#") else ""))
    return out


def _hydra_options(group: str) -> list[str]:
    """The options of a Hydra group on Hydra's config search path (its own, the installed
    plugins', ours); none outside a Hydra app."""
    from hydra.core.global_hydra import GlobalHydra

    if not GlobalHydra.instance().is_initialized():
        return []
    return list(GlobalHydra.instance().config_loader().get_group_options(group))


def config_groups(name: str) -> list[tuple[str, bool]]:
    """``(group, chosen by hand)`` of ``name``: a group with the groups in its folder, or, for a
    primary config (``CONF_DIR/<name>.yaml``), every group its defaults list names (a group its
    defaults select by interpolation, ``agent_budget: ${agent}_${trainer}``, is not chosen by
    hand) and :data:`HYDRA_GROUPS`."""
    primary = CONF_DIR / f"{name}.yaml"
    if not primary.is_file():
        return [(g, True) for g in _with_subgroups(name)]
    out: list[tuple[str, bool]] = []
    for entry in OmegaConf.to_container(OmegaConf.load(primary)).get("defaults", []):
        if not isinstance(entry, dict):  # _self_, or a config of the same level
            continue
        ((key, value),) = entry.items()
        group = key.split()[-1].split("@")[0].lstrip("/")  # optional / override, @package
        if group.startswith("hydra/") or any(group == g for g, _ in out):
            continue
        out += [(g, "${" not in str(value)) for g in _with_subgroups(group)]
    return out + [(g, True) for g in HYDRA_GROUPS]


def _with_subgroups(group: str) -> list[str]:
    subgroups = sorted({str(p.parent.relative_to(d)) for d in config_dirs()
                        for p in (d / group).rglob("*/*.yaml")})  # fmt: skip
    return [group, *subgroups]


def _groups_help(*names: str) -> str:
    from hydra.core.hydra_config import HydraConfig

    chosen = dict(HydraConfig.get().runtime.choices) if HydraConfig.initialized() else {}
    lines = []
    for group, by_hand in [g for name in names for g in config_groups(name)]:
        options = group_options(group)
        if not by_hand:  # names only, on (wrapped) lines of their own
            listed = ", ".join(name for name, _ in options)
            lines.append(_wrapped(f"{group}: (chosen by the other groups) {listed}"))
            continue
        lines.append(f"{group}:")
        width = max(len(name) for name, _ in options)
        for name, summary in options:
            summary += " (default)" if chosen.get(group) == name else ""
            lines.append(f"  {name:<{width}}  {summary.strip()}".rstrip())
    return _literal("\n".join(lines))


def _config_help(*, _root_: DictConfig) -> str:
    """The composed config without ``hydra``: one ``node: key=value ...`` line per config node
    (the top-level keys first, without a node), wrapped."""
    tree = OmegaConf.to_container(_root_, resolve=False)
    tree.pop("hydra", None)
    lines: list[str] = []

    def walk(node: dict, path: str) -> None:
        leaves = [f"{k}={_value(v)}" for k, v in node.items() if not _is_node(v)]
        if leaves:
            lines.append(_wrapped(" ".join(leaves), f"{path}: " if path else ""))
        for k, v in node.items():
            if _is_node(v):
                walk(v, f"{path}.{k}" if path else str(k))

    walk(tree, "")
    return _literal("\n".join(lines))


def _literal(text: str) -> str:
    """``text`` as it reads inside Hydra's help template (a ``string.Template``: ``$$`` is a
    ``$``, so an interpolation such as ``${seed}`` shows as written)."""
    return text.replace("$", "$$")


def _is_node(value: Any) -> bool:
    return isinstance(value, dict) and bool(value)


def _value(value: Any) -> str:
    """A value as an override writes it (``null``, ``true``, ``[256,256]``)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, list):
        return "[" + ",".join(_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{}"
    text = str(value)
    return repr(text) if not text or any(c.isspace() for c in text) else text


def _wrapped(text: str, prefix: str = "") -> str:
    return textwrap.fill(text, HELP_WIDTH, initial_indent=prefix, subsequent_indent="    ",
                         break_long_words=False, break_on_hyphens=False)  # fmt: skip


# -- run dirs -------------------------------------------------------------------------------------
def _output_subdir(resume: Any, *, _root_: DictConfig) -> str | None:
    if resume:
        return None
    output_dir = OmegaConf.select(_root_, "hydra.runtime.output_dir", default=None)
    if not output_dir or "existing" not in _root_:  # not yet a job's dir, or not train's config
        return ".hydra"
    from uav_torchrl.training.run_dir import existing_action  # lazy: keeps torch out of the
    # package's import (this module registers the resolvers when uav_torchrl is imported)

    total = OmegaConf.select(_root_, "trainer.total_frames", default=None)
    action = existing_action(Path(output_dir), _root_.get("existing"), total)
    return None if action in ("refuse", "keep", "resume") else ".hydra"


def _register_resolvers() -> None:
    resolvers: dict[str, Callable[..., Any]] = {
        "uav_run_dir": lambda resume, default: str(resume) if resume else default,
        "uav_output_subdir": _output_subdir,
        "uav_flat": lambda text: str(text).replace("/", "-"),
        "uav_dirname_excludes": dirname_excludes,
        "uav_groups": _groups_help,
        "uav_config": _config_help,
        "uav_mul": lambda *xs: functools.reduce(lambda a, b: a * b, (int(x) for x in xs), 1),
        "uav_sum": lambda *xs: sum(int(x) for x in xs),
    }
    for name, fn in resolvers.items():
        if not OmegaConf.has_resolver(name):
            OmegaConf.register_new_resolver(name, fn)


# -- errors ---------------------------------------------------------------------------------------
def entry_point(main: Callable[[DictConfig], Any]) -> Callable[[DictConfig], Any]:
    """Wraps a Hydra task function: the keys every entry point has (``seed``, ``device``) are
    checked first, and an error the user can fix (a config value, a checkpoint, a run dir:
    ``ValueError`` and its kin, see :func:`uav_torchrl.errors.user_error`) prints one line on
    stderr and exits with its status (:func:`uav_torchrl.errors.exit_status`: 2 for bad input,
    3 for a run that turned non-finite, 4 for a collector's worker that died);
    ``HYDRA_FULL_ERROR=1`` raises it with its traceback instead. A run dir that this failed
    start made (nothing but Hydra's files and empty logger folders) is removed; one that was
    there before stays. Other errors are Hydra's (a traceback, exit 1)."""

    @functools.wraps(main)
    def wrapper(cfg: DictConfig) -> Any:
        made = _made_by_this_start()
        try:
            check_shared_keys(cfg)
            return main(cfg)
        except Exception as err:
            found = user_error(err)
            if found is None or _full_error():
                err.uav_from_task = True  # a bug inside the run: Hydra's traceback, exit 1
                raise
            if made is not None:
                _remove_if_empty(made)
            _exit(found, exit_status(found))

    return wrapper


def check_shared_keys(cfg: DictConfig) -> None:
    """``seed`` is an int in ``[0, inf)`` and ``device`` one torch has here (where a config has
    them): checked before anything is built, so the message names the key."""
    if "seed" in cfg:
        check_number("seed", cfg.seed, 0, integer=True)
    if "device" in cfg:
        check_device("device", cfg.device)


def check_device(field: str, value: Any) -> None:
    """Raises a :class:`ConfigError` unless torch can place tensors on ``value`` here (``cpu``,
    ``cuda``/``cuda:N`` with that GPU, ``mps`` where it exists)."""
    import torch

    available = ["cpu"]
    if torch.cuda.is_available():
        available += ["cuda"] + [f"cuda:{i}" for i in range(torch.cuda.device_count())]
    if torch.backends.mps.is_available():
        available.append("mps")
    allowed = ", ".join(available)
    try:
        device = torch.device(value)
    except (RuntimeError, TypeError) as err:
        raise ConfigError(field, value, allowed, "is not a device") from err
    index_ok = (
        device.type != "cuda" or device.index is None or (device.index < torch.cuda.device_count())
    )
    if device.type not in {a.split(":")[0] for a in available} or not index_ok:
        raise ConfigError(field, value, allowed, "is not available")


def _full_error() -> bool:
    return os.environ.get("HYDRA_FULL_ERROR") == "1"


def _exit(message: Any, status: int | None = None) -> NoReturn:
    print(f"error: {' '.join(str(message).split())}", file=sys.stderr)
    print(HINT, file=sys.stderr)
    sys.exit(EXIT_BAD_INPUT if status is None else status)


class RunDirRecorder(Callback):
    """A Hydra callback (``hydra.callbacks.run_dirs``) that records, before Hydra makes a
    single run's dir, which of that dir and its parents exist: a failed start removes only what
    this command made (:func:`_remove_if_empty`)."""

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        global _EXISTED
        try:
            run_dir = Path(str(OmegaConf.select(config, "hydra.run.dir"))).absolute()
        except Exception:  # an interpolation only a job can resolve: nothing is removed
            _EXISTED = None
            return
        _EXISTED = {p for p in (run_dir, *run_dir.parents) if p.exists()}


_EXISTED: set[Path] | None = None  # what existed before this single run's dir was made


def _made_by_this_start() -> Path | None:
    """The job's run dir if this command made it and it holds nothing but what Hydra has just
    written into it (its ``.hydra/`` and an empty log file); None for a dir that was there
    before, one that already holds files, or outside a Hydra job."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    if not HydraConfig.initialized():
        return None
    hc = HydraConfig.get()
    run_dir = Path(hc.runtime.output_dir).absolute()
    if hc.mode != RunMode.MULTIRUN and (_EXISTED is None or run_dir in _EXISTED):
        return None  # unknown, or there before this command
    log_file = run_dir / f"{hc.job.name}.log"
    hydra_files = {f"{hc.job.name}.log"} | ({hc.output_subdir} if hc.output_subdir else set())
    names = {p.name for p in run_dir.iterdir()} if run_dir.is_dir() else set()
    fresh = names <= hydra_files and (not log_file.is_file() or log_file.stat().st_size == 0)
    return run_dir if fresh else None


def _remove_if_empty(run_dir: Path) -> None:
    """Removes ``run_dir`` (made by this failed start) if it holds only start-up files, and,
    for a single run, its parents that this command made and left empty; never the working
    dir or one of its parents."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    hc = HydraConfig.get()
    cwd = Path.cwd().resolve()
    if run_dir.resolve() == cwd or run_dir.resolve() in cwd.parents:
        return
    names = {p.name for p in run_dir.iterdir()} if run_dir.is_dir() else set()
    if not names <= _START_ONLY | {f"{hc.job.name}.log"}:
        return
    shutil.rmtree(run_dir, ignore_errors=True)
    if hc.mode == RunMode.MULTIRUN or _EXISTED is None:
        return  # a sweep's dir is shared by its jobs
    parent = run_dir.parent
    while parent not in _EXISTED and parent.resolve() != cwd and not any(parent.iterdir()):
        parent.rmdir()  # outputs/train/ made for this run alone
        parent = parent.parent


def hydra_error(err: BaseException) -> str | None:
    """One line for an error of Hydra's own that the user can fix (an unknown key, with the
    closest one; an unknown group option, with the options; an override it cannot parse; any
    other composition error), or None (not one)."""
    from hydra.errors import (
        ConfigCompositionException,
        MissingConfigException,
        OverrideParseException,
        SearchPathException,
    )
    from omegaconf.errors import ConfigAttributeError, ConfigKeyError

    if isinstance(err, MissingConfigException) and err.options and err.missing_cfg_file:
        group, _, name = err.missing_cfg_file.rpartition("/")
        return f"{group}={name} is not an option of {group}: allowed {', '.join(err.options)}"
    cause = err.__cause__
    unknown = isinstance(cause, ConfigKeyError | ConfigAttributeError) and (
        "not in struct" in str(cause)
    )
    if isinstance(err, ConfigCompositionException) and unknown:
        parent, key = cause.parent_node, str(cause.key)
        full_key = str(cause.full_key) if cause.full_key else key
        if isinstance(parent, DictConfig) and full_key.endswith(key):
            prefix = full_key[: -len(key)]
            keys = [str(k) for k in parent]
            close = difflib.get_close_matches(key, keys, n=1)
            hint = (f"did you mean {prefix}{close[0]}?" if close
                    else f"{prefix.rstrip('.') or 'the config'} has {', '.join(keys)}")  # fmt: skip
            return f"{full_key} is not a config key: {hint}"
    if isinstance(err, OverrideParseException):
        message, *_ = err.message.splitlines()
        return f"cannot parse the override {err.override!r}: {message}"
    if isinstance(err, ConfigCompositionException | SearchPathException):
        return f"{err}: {cause}" if cause is not None else str(err)
    return None


def one_line_hydra_errors() -> None:
    """Hydra reports its own errors (composition, override parsing: raised before any task
    function runs) in ``hydra._internal.utils.run_and_report``, as several lines with exit
    status 1; it has no public hook for them. Wraps that function so that those errors print
    one line and exit with ``EXIT_BAD_INPUT``; every other error (and all of them with
    ``HYDRA_FULL_ERROR=1``), and any raised inside a task function, goes on to Hydra's report
    unchanged. The entry modules install it when they are imported (not ``uav_torchrl``
    itself: a user's own Hydra app that imports the package keeps Hydra's reports)."""
    from hydra._internal import utils as hydra_utils

    report = hydra_utils.run_and_report
    if getattr(report, "one_line", False):
        return

    @functools.wraps(report)
    def run_and_report(func: Callable[[], Any]) -> Any:
        def checked() -> Any:
            try:
                return func()
            except Exception as err:
                if getattr(err, "uav_from_task", False):  # raised inside the run: a bug
                    raise
                message = hydra_error(err)
                if message is None or _full_error():
                    raise
                _exit(message)

        return report(checked)

    run_and_report.one_line = True  # type: ignore[attr-defined]
    hydra_utils.run_and_report = run_and_report


_register_resolvers()
