"""Tasks (SPEC 1.6): sensor layouts, padded to ``N_max``, with optional per-task rates.

A :class:`Task` batch holds one task per row; the batched env holds one task per batch element.
"""

from __future__ import annotations

import torch
from tensordict import tensorclass
from torch import Tensor

from uav_torchrl.envs.config import UAVEnvConfig
from uav_torchrl.errors import ConfigError


@tensorclass
class Task:
    """A batch of tasks.

    Attributes:
        positions: ``[*, N_max, 2]`` sensor positions (m); padded rows are 0.
        mask: ``[*, N_max]`` bool, True for the sensors that exist.
        sample_rate: ``[*]`` packet arrival rate ``lambda0`` per slot.
        solar_prob: ``[*]`` solar arrival probability ``lambda1``.
    """

    positions: Tensor
    mask: Tensor
    sample_rate: Tensor
    solar_prob: Tensor

    @property
    def n_sensors(self) -> Tensor:
        """``[*]`` number of real sensors of each task."""
        return self.mask.sum(-1)


def check_tasks(tasks: Task, cfg: UAVEnvConfig, rows: int) -> None:
    """Raises a ``ValueError`` naming the first field of ``tasks`` (``rows`` tasks, padded to
    ``cfg.n_max``) that is malformed or out of range."""
    if tasks.positions.shape != (rows, cfg.n_max, 2) or tasks.mask.shape != (rows, cfg.n_max):
        raise ValueError(
            f"tasks.positions must be [{rows}, {cfg.n_max}, 2] and tasks.mask [{rows}, "
            f"{cfg.n_max}] (one row per env id, padded to max_sensors), got "
            f"{list(tasks.positions.shape)} and {list(tasks.mask.shape)}"
        )
    inside = ((tasks.positions >= 0) & (tasks.positions <= cfg.area_size)).all(-1)
    checks = {
        f"tasks.positions (inside [0, area_size={cfg.area_size}]^2)": (inside | ~tasks.mask).all(),
        "tasks.mask (at least one sensor per task)": tasks.mask.any(-1).all(),
        "tasks.sample_rate (>= 0)": (tasks.sample_rate >= 0).all(),
        "tasks.solar_prob (in [0, 1])": ((tasks.solar_prob >= 0) & (tasks.solar_prob <= 1)).all(),
    }
    for name, ok in checks.items():
        if not ok:
            raise ValueError(f"{name}: out of range in the given tasks")


def make_task(
    positions: Tensor,
    cfg: UAVEnvConfig,
    sample_rate: float | None = None,
    solar_prob: float | None = None,
) -> Task:
    """One task from ``[N, 2]`` positions, padded to ``cfg.n_max``; rates default to cfg's."""
    n = positions.shape[0]
    if n > cfg.n_max:
        raise ValueError(f"task has {n} sensors: must be at most max_sensors={cfg.n_max}")
    padded = torch.zeros(cfg.n_max, 2, dtype=torch.float32)
    padded[:n] = positions.to(torch.float32)
    mask = torch.arange(cfg.n_max) < n
    return Task(
        positions=padded,
        mask=mask,
        sample_rate=torch.tensor(cfg.sample_rate if sample_rate is None else sample_rate),
        solar_prob=torch.tensor(cfg.solar_prob if solar_prob is None else solar_prob),
        batch_size=[],
    )


def default_task(cfg: UAVEnvConfig) -> Task:
    """The config's task: ``sensor_positions`` if given, else ``n_sensors`` uniform draws from
    ``task_seed``."""
    if cfg.sensor_positions is not None:
        positions = torch.tensor(cfg.sensor_positions, dtype=torch.float32)
    else:
        gen = torch.Generator().manual_seed(cfg.task_seed)
        positions = torch.rand(cfg.n_sensors, 2, generator=gen) * cfg.area_size
    return make_task(positions, cfg)


class TaskSampler:
    """Draws tasks: ``N`` uniform in ``[n_min, n_max]``, positions uniform in the area (SPEC 1.6).

    Args:
        cfg: the env config; its ``n_max`` is the padding width, its rates the task rates unless
            ranges are given.
        n_min, n_max: inclusive range of sensor counts (``n_max <= cfg.n_max``).
        sample_rate_range, solar_prob_range: optional ``(low, high)`` to draw ``lambda0`` and
            ``lambda1`` uniformly per task.
        seed: seed of the sampler's own generator.
    """

    def __init__(
        self,
        cfg: UAVEnvConfig,
        n_min: int,
        n_max: int,
        sample_rate_range: tuple[float, float] | None = None,
        solar_prob_range: tuple[float, float] | None = None,
        seed: int = 0,
    ) -> None:
        if not 1 <= n_min <= n_max <= cfg.n_max:
            raise ValueError(
                f"TaskSampler n_min={n_min}, n_max={n_max} out of range: need "
                f"1 <= n_min <= n_max <= max_sensors={cfg.n_max}"
            )
        for name, rng, hi in (
            ("sample_rate_range", sample_rate_range, float("inf")),
            ("solar_prob_range", solar_prob_range, 1.0),
        ):
            if rng is not None and not 0.0 <= rng[0] <= rng[1] <= hi:
                raise ValueError(f"{name}={list(rng)} out of range: need 0 <= low <= high <= {hi}")
        self.cfg, self.n_min, self.n_max = cfg, n_min, n_max
        self.sample_rate_range, self.solar_prob_range = sample_rate_range, solar_prob_range
        self.generator = torch.Generator().manual_seed(seed)

    @classmethod
    def from_options(cls, cfg: UAVEnvConfig, options: dict) -> TaskSampler:
        """A sampler from config options (``n_min``, ``n_max``, ``sample_rate_range``,
        ``solar_prob_range``, ``seed``); ``n_max`` defaults to the padding width
        ``cfg.n_max``, ``n_min`` to 1. An unknown option or an ``n_max`` beyond the padding
        is a :class:`~uav_torchrl.errors.ConfigError` naming it."""
        options = dict(options)
        n_max, n_min = options.pop("n_max", cfg.n_max), options.pop("n_min", 1)
        seed = options.pop("seed", 0)
        for name in set(options) - {"sample_rate_range", "solar_prob_range"}:
            raise ConfigError(name, options[name], "n_min, n_max, sample_rate_range, "
                              "solar_prob_range, seed", "is not a task option")  # fmt: skip
        if not isinstance(n_max, int) or n_max > cfg.n_max:
            raise ConfigError("n_max", n_max, f"an int <= env.max_sensors ({cfg.n_max}): the "
                              "networks are sized by the padded width")  # fmt: skip
        ranges = {k: tuple(v) if v is not None else None for k, v in options.items()}
        return cls(cfg, n_min, n_max, seed=seed, **ranges)

    def sample(self, num: int) -> Task:
        """``num`` tasks, a :class:`Task` of batch size ``[num]``."""
        gen, cfg = self.generator, self.cfg
        counts = torch.randint(self.n_min, self.n_max + 1, (num,), generator=gen)
        mask = torch.arange(cfg.n_max) < counts[:, None]
        positions = torch.rand(num, cfg.n_max, 2, generator=gen) * cfg.area_size * mask[..., None]
        return Task(
            positions=positions,
            mask=mask,
            sample_rate=self._rate(num, self.sample_rate_range, cfg.sample_rate),
            solar_prob=self._rate(num, self.solar_prob_range, cfg.solar_prob),
            batch_size=[num],
        )

    def _rate(self, num: int, rng: tuple[float, float] | None, default: float) -> Tensor:
        if rng is None:
            return torch.full((num,), default)
        return torch.empty(num).uniform_(rng[0], rng[1], generator=self.generator)
