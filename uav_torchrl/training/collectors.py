"""The multi-process collectors. ``trainer.collector=multi_sync``: TorchRL's
``MultiSyncCollector`` over worker processes (:func:`multi_sync_collector`).
``trainer.collector=ray``: TorchRL's ``RayCollector`` over Ray actors, each a TorchRL
``Collector`` of its share of the envs (:func:`ray_collector`), and the one-line errors of a
worker that failed (:func:`ray_worker_errors`). :class:`~uav_torchrl.training.experiment.Experiment`
builds both from the same per-worker env factories and seeds, and each worker seeds its own
torch with its envs' seed."""

from __future__ import annotations

import functools
import math
import multiprocessing
import re
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.collectors import BaseCollector, Collector, MultiSyncCollector
from torchrl.envs import EnvBase

from uav_torchrl.errors import ConfigError, WorkerLostError, user_error

RAY_WORKER_FAILED = "trainer.collector=ray: worker {} failed"  # + ": <its error type>: <message>"


class SeededWorker(Collector):
    """One worker process of ``trainer.collector=multi_sync``: TorchRL's ``Collector`` whose
    process seeds torch with ``seeds[worker_idx]`` (its envs' seed) before it builds anything.
    Without it a worker's torch starts from a seed drawn afresh in each process, and a run's
    exploration noise is not reproducible from its seed."""

    def __init__(self, *args: Any, seeds: Sequence[int], worker_idx: int = 0,
                 **kwargs: Any) -> None:  # fmt: skip
        torch.manual_seed(seeds[worker_idx])
        super().__init__(*args, worker_idx=worker_idx, **kwargs)


def multi_sync_collector(
    factories: list[Callable[[], EnvBase]], policy: Any, *, seeds: Sequence[int],
    **collector_kwargs: Any,
) -> MultiSyncCollector:  # fmt: skip
    """TorchRL's ``MultiSyncCollector``: one :class:`SeededWorker` process per env factory,
    its torch seeded with ``seeds[w]``, a batch their steps concatenated (``[num_envs, T]``)."""
    if multiprocessing.get_start_method(allow_none=True) not in ("fork", "spawn", "forkserver"):
        # a joblib (loky) job's own start method cannot start TorchRL's worker processes
        multiprocessing.set_start_method("spawn", force=True)
    worker = functools.partial(SeededWorker, seeds=tuple(seeds))
    return MultiSyncCollector(factories, policy, cat_results=0, collector_class=worker,
                              **collector_kwargs)  # fmt: skip


class RayWorker(Collector):
    """One Ray actor of ``trainer.collector=ray``: TorchRL's ``Collector`` whose process seeds
    torch with ``seed`` (its envs' seed, as the single collector's process is seeded with the
    run's) and whose errors carry one line naming the worker (:func:`ray_worker_errors`)."""

    def __init__(self, *args: Any, seed: int, worker_idx: int = 0, **kwargs: Any) -> None:
        self._failed = RAY_WORKER_FAILED.format(worker_idx)
        torch.manual_seed(seed)
        with self._own_errors():
            super().__init__(*args, worker_idx=worker_idx, **kwargs)

    def __bool__(self) -> bool:
        # Ray's error path tests `if actor`: a collector's __len__ raises there (it has no
        # total_frames), which kills the actor and hides the error behind Ray's own
        return True

    def next(self) -> TensorDictBase:
        with self._own_errors():
            return super().next()

    @contextmanager
    def _own_errors(self) -> Iterator[None]:
        """A ``ValueError`` for an error the user can fix (:func:`user_error`, Hydra's wrapper
        taken off), else a ``RuntimeError``; one line naming the worker and the error."""
        try:
            yield
        except Exception as err:
            own = user_error(err)
            message = " ".join(str(own or err).split())
            kind = RuntimeError if own is None else ValueError
            raise kind(f"{self._failed}: {type(own or err).__name__}: {message}") from err


def ray_collector(factories: list[Callable[[], EnvBase]], policy: torch.nn.Module, *,
                  seeds: list[int], address: str, cpus_per_worker: float,
                  frames_per_batch: int, total_frames: int, device: str,
                  **collector_kwargs: Any) -> BaseCollector:  # fmt: skip
    """TorchRL's ``RayCollector``: one :class:`RayWorker` actor (``cpus_per_worker`` CPUs) per
    env factory, its process seeded with ``seeds[w]``, each collecting ``frames_per_batch /
    workers`` frames of a batch, stacked ``[workers, envs, T]``. ``address="local"`` starts a
    Ray instance on this machine, shut down with the collector; another address (``host:port``,
    ``auto``) joins that cluster. The weight sync (a gloo group, seconds to set up) is set up
    here, so the workers hold ``policy``'s weights and buffers when this returns; a failed
    worker's error is raised as one line."""
    import ray
    from torchrl.collectors.distributed import RayCollector

    joined = ray.is_initialized()
    cpus = math.ceil(len(factories) * cpus_per_worker)  # Ray takes whole CPUs for an instance
    init = {"address": address, "include_dashboard": False,  # "local": a new instance, always
            "num_cpus": cpus if address == "local" else None,
            "log_to_driver": False, "logging_level": "warning"}  # fmt: skip
    main_thread = threading.current_thread() is threading.main_thread()
    sigterm = signal.getsignal(signal.SIGTERM) if main_thread else None
    with ray_worker_errors():
        try:
            collector = RayCollector(
                factories, policy, frames_per_batch=frames_per_batch, total_frames=total_frames,
                device=device, sync=True, collector_class=RayWorker, ray_init_config=init,
                collector_kwargs=[{**collector_kwargs, "seed": s} for s in seeds],
                remote_configs={"num_cpus": cpus_per_worker},
            )  # fmt: skip
        except (ConnectionError, TimeoutError) as err:  # no cluster at that address
            if not joined:
                ray.shutdown()
            raise ConfigError("trainer.ray.address", address, "local, or the address of a "
                              "running Ray cluster (host:port, auto, ray://host:port)",
                              f"cannot be reached ({' '.join(str(err).split())[:200]})",
                              ) from err  # fmt: skip
        except BaseException:
            if not joined:  # the half-built collector's traceback holds its Ray instance
                ray.shutdown()
            raise
        finally:
            if main_thread:  # ray.init installs a SIGTERM handler that outlives the run
                signal.signal(signal.SIGTERM, sigterm)
        try:
            collector.update_policy_weights_()
        except BaseException:
            collector.shutdown()
            raise
    return collector


def check_workers_alive(collector: BaseCollector, timeout: float = 30.0) -> None:
    """Asks every Ray worker of ``collector`` for a sign of life (a no-op call, answered at
    once): a worker that died is a Ray error here (one line through :func:`ray_worker_errors`),
    before the weight sync would wait on it for a minute. Other collectors pass."""
    workers = getattr(collector, "remote_collectors", None)
    if not workers:
        return
    import ray

    ray.get([w.__ray_ready__.remote() for w in workers], timeout=timeout)


@contextmanager
def ray_worker_errors(stopping: Callable[[], bool] = lambda: False) -> Iterator[None]:
    """Raises the error of a failed Ray worker as one line that names the worker and its own
    error (``trainer.collector=ray: worker 1 failed: ConfigError: ...``), in place of Ray's dump
    of both processes' tracebacks: a ``ValueError`` where the worker's error is one the user can
    fix (the entry points print it and exit 2), else a ``RuntimeError``. Other errors pass. A Ray
    error (or the ``OSError`` of a pipe to a Ray process that is gone) while ``stopping()`` ends
    the block quietly: the stop signal reached the workers too (Slurm's SIGTERM goes to all of a
    job's processes; a terminal's Ctrl-C to its group)."""
    try:
        yield
    except Exception as err:
        ray = sys.modules.get("ray")
        if ray is None:
            raise
        if stopping() and isinstance(err, ray.exceptions.RayError | OSError):
            return  # the workers or Ray's own processes went with the signal (a broken pipe)
        if not isinstance(err, ray.exceptions.RayError):
            raise
        text = re.sub(r"\x1b\[[0-9;]*m", "", str(err))  # Ray colours the actor's name
        failed = re.escape(RAY_WORKER_FAILED).replace(r"\{\}", r"\d+")
        found = re.search(rf"(ValueError|RuntimeError): ({failed}: .*)", text)
        if found is None:  # a worker that died (killed, out of memory): Ray's first line
            first = text.strip().splitlines()[0]
            died = isinstance(err, ray.exceptions.RayActorError)
            raise (WorkerLostError if died else RuntimeError)(
                f"trainer.collector=ray: {first}"
            ) from None
        raise (ValueError if found[1] == "ValueError" else RuntimeError)(found[2]) from None
