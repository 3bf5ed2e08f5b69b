"""The training experiment: collect → update → log → evaluate → checkpoint; the agent consumes
the collector's batches and says when an iteration is complete (one on-policy batch for CADRL,
the phases of a meta-iteration for MLCADRL; see :class:`~uav_torchrl.agents.base.Agent`).

It is the only training code that reads Hydra's config; everything it calls takes typed
arguments. ``resume=RUN_DIR`` continues the run kept in that dir from ``checkpoints/last.pt``.

Every evaluation during training logs one line (frames, the evaluated and the training return or
cost): the run's log and console show its progress. ``trainer.progress`` adds a progress bar
when stderr is a terminal (the lines then print above it); redirected to a file, the lines
alone are the progress.
"""

from __future__ import annotations

import functools
import importlib.util
import json
import logging
import math
import numbers
import shutil
import signal
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext
from pathlib import Path
from typing import Any

import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.collectors import Collector
from torchrl.envs import EnvBase
from tqdm import tqdm
from tqdm.contrib.logging import logging_redirect_tqdm

from uav_torchrl.components import check_targets, make_agent
from uav_torchrl.envs import UAVDataCollectionEnv
from uav_torchrl.envs import keys as K
from uav_torchrl.errors import (
    ComponentError,
    ConfigError,
    TrainingDivergedError,
    WorkerLostError,
    check_bool,
    check_choice,
    check_number,
    config_scope,
)
from uav_torchrl.training.checkpoint import (
    CheckpointError,
    config_mismatch,
    load_checkpoint,
    rng_state,
    save_checkpoint,
    set_rng_state,
)
from uav_torchrl.training.collectors import (
    check_workers_alive,
    multi_sync_collector,
    ray_collector,
    ray_worker_errors,
)
from uav_torchrl.training.evaluation import evaluation_report
from uav_torchrl.training.logging import MetricsLogger, make_backend, read_rows, write_whole
from uav_torchrl.training.resume import ABSENT, RESUMABLE, checkpoint_path, kept_checkpoint
from uav_torchrl.training.returns import EpisodeReturns

log = logging.getLogger(__name__)

# Diagnostics that are NaN by definition in some batches (a constant critic target).
MAY_BE_NAN = {"loss/explained_variance"}
# trainer.collector: one in-process collector, TorchRL's multi-process synchronous one, or its
# RayCollector (Ray actors on this machine or a cluster)
COLLECTORS = ("single", "multi_sync", "ray")
WORKER_SEED_STRIDE = 1_000_003  # worker w's envs are seeded seed + (w + 1) * this


def collection_env(env_cfg: DictConfig, num_envs: int, seed: int, device: str) -> EnvBase:
    """A batched env of ``env_cfg``, as a worker process of a multi-process collector builds it
    (a module-level function, so that it pickles)."""
    return instantiate(env_cfg, batch_size=[num_envs], seed=seed, device=device)


def whole(total: int, step: int) -> str:
    """The budgets next to ``total`` that are whole multiples of ``step``: ``3000 or 6000``."""
    below = total // step * step
    return " or ".join(str(v) for v in (below, below + step) if v > 0)


def fresh_networks(agent_cfg: DictConfig, checkpoint: dict | None) -> dict[str, Any]:
    """Constructor overrides for an agent whose state comes from ``checkpoint``: no
    ``init_from`` (the checkpoint's weights replace those anyway, and the source run need not
    exist any more) and no ``warm_start`` (its demonstrations were played before)."""
    if checkpoint is None:
        return {}
    return {key: None for key in ("init_from", "warm_start") if key in agent_cfg}


class Experiment:
    """One training run.

    Args:
        cfg: the composed train config (``agent``, ``env``, ``trainer``, ``logger``, ``seed``,
            ``device``, ``resume``).
        run_dir: the output folder (Hydra's run dir); replaced by ``cfg.resume`` when resuming.
        name: the agent's name in ``eval.json`` (the ``agent`` config choice).
        before_writing: called once everything is built and checked, before the run writes
            anything into ``run_dir`` (``existing=overwrite`` deletes the earlier run there).
        choices: the config group choices (Hydra's ``runtime.choices``, ``{"agent": "cadrl",
            ...}``), kept in the checkpoint so that a resume with another choice is named as
            one; None when unknown.
    """

    def __init__(self, cfg: DictConfig, run_dir: Path, name: str = "agent",
                 choices: dict[str, Any] | None = None,
                 before_writing: Callable[[], None] | None = None) -> None:  # fmt: skip
        self.cfg, self.name, self.choices = cfg, name, choices
        self._before_writing = before_writing
        resume = Path(cfg.resume) if cfg.get("resume") else None
        if resume is not None and resume.suffix == ".pt":  # RUN_DIR/checkpoints/last.pt
            resume = resume.parents[1]
        self.run_dir = resume or Path(run_dir)
        self.ckpt_path = checkpoint_path(self.run_dir)
        self.iteration, self.frames = 0, 0
        self.stopped_by: int | None = None  # the signal that stopped the run
        # seconds spent collecting and in the agent's updates since the last logged iteration
        self._time = {"collect": 0.0, "update": 0.0}
        self._setup()

    # -- set-up -----------------------------------------------------------------------------------
    def _setup(self) -> None:
        """validate → seed → envs → agent → collector → logger → (resume) RNG states."""
        checkpoint = self._validate()
        torch.manual_seed(self.cfg.seed)
        with config_scope("env"):
            self._make_envs()
        self._stagger = self._stagger_groups()
        self.agent = make_agent(self.cfg.agent, env=self.env, device=self.cfg.device,
                                **fresh_networks(self.cfg.agent, checkpoint))  # fmt: skip
        if self.multi_process and self.agent.steers_env:
            raise ConfigError("trainer.collector", self.cfg.trainer.collector,
                              f"single for agent={self.name} (it sets the training envs' "
                              "tasks between batches, which workers would not see)")  # fmt: skip
        t, batches = self.cfg.trainer, self.agent.batches_per_iteration
        if batches > 1 and t.total_frames % (batches * t.frames_per_batch):
            raise ConfigError("trainer.total_frames", t.total_frames,
                              whole(t.total_frames, batches * t.frames_per_batch),
                              f"is not whole iterations of this agent ({batches} batches of "
                              f"trainer.frames_per_batch={t.frames_per_batch})")  # fmt: skip
        if t.get("compile_update", False) and not self.agent.compile_update():
            raise ConfigError("trainer.compile_update", True, "false for agent="
                              f"{self.name}: it has no compiled update (the off-policy "
                              "agents dqn, ddpg, pdqn, mpdqn have)")  # fmt: skip
        self.agent.setup_evaluation(self.eval_env)
        if checkpoint is not None:
            self._restore_progress(checkpoint)
        else:
            self.frames = self.agent.pretraining_frames
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._make_collector()
        self._returns = EpisodeReturns(self.cfg.trainer.num_envs, self.cfg.device)
        self._kept = set(self.cfg.trainer.get("keep_checkpoints") or [])
        try:
            if self._before_writing is not None:  # all is built: an earlier run may go now
                self._before_writing()
            self._make_logger(checkpoint)
            self._start_iteration = 0  # the iteration count when the envs last started afresh
            self._good_iteration = checkpoint["iteration"] if checkpoint else None
            if checkpoint is not None:  # last: building the collector may draw random numbers
                set_rng_state(checkpoint["rng"])
                if "env_rng" in checkpoint and isinstance(self.env, UAVDataCollectionEnv):
                    self.env.set_rng_state(checkpoint["env_rng"])
                self._restore_episodes(checkpoint)
        except BaseException:
            self.collector.shutdown()  # a failed start leaves no workers (processes, Ray actors)
            raise

    def _validate(self) -> dict[str, Any] | None:
        t = self.cfg.trainer
        for name in ("total_frames", "frames_per_batch", "num_envs", "eval_interval",
                     "checkpoint_interval", "eval_episodes"):  # fmt: skip
            check_number(f"trainer.{name}", t[name], 1, integer=True)
        if t.frames_per_batch % t.num_envs:
            raise ConfigError(
                "trainer.frames_per_batch", t.frames_per_batch,
                f"a multiple of trainer.num_envs={t.num_envs}",
            )  # fmt: skip
        if t.total_frames % t.frames_per_batch:  # the collector would round up, past the budget
            raise ConfigError("trainer.total_frames", t.total_frames,
                              whole(t.total_frames, t.frames_per_batch), "is not whole batches "
                              f"of trainer.frames_per_batch={t.frames_per_batch}")  # fmt: skip
        for name in ("stagger", "compile_policy", "compile_update", "progress", "eval_at_start"):
            check_bool(f"trainer.{name}", t.get(name, False))
        for i, kept in enumerate(t.get("keep_checkpoints") or []):
            check_number(f"trainer.keep_checkpoints[{i}]", kept, 1, integer=True)
        check_choice("trainer.collector", t.get("collector", "single"), COLLECTORS)
        if self.multi_process:
            check_number("trainer.workers", t.workers, 2, integer=True)
            if t.num_envs % t.workers:
                raise ConfigError("trainer.workers", t.workers,
                                  f"a divisor of trainer.num_envs={t.num_envs} (each worker "
                                  "steps as many envs)")  # fmt: skip
            if t.get("stagger", False):
                raise ConfigError("trainer.stagger", True, f"false with trainer.collector="
                                  f"{t.collector} (its workers reset their envs)")  # fmt: skip
        if t.get("collector") == "ray":
            self._validate_ray()
        if not self.cfg.get("resume"):
            return None
        checkpoint = load_checkpoint(self.ckpt_path)
        diff = config_mismatch(checkpoint["config"], self._plain_config(), RESUMABLE, ABSENT)
        if diff:
            raise CheckpointError(
                f"{self.ckpt_path} was trained with another config: {'; '.join(diff)}"
            )
        return checkpoint

    def _validate_ray(self) -> None:
        if importlib.util.find_spec("ray") is None:
            raise ConfigError("trainer.collector", "ray", "single or multi_sync (or install "
                              "the ray extra: pip install '.[ray]')",
                              "needs the ray package")  # fmt: skip
        if str(self.cfg.device) != "cpu":
            raise ConfigError("device", self.cfg.device, "cpu with trainer.collector=ray (Ray "
                              "gives its workers CPUs only)")  # fmt: skip
        options = self.cfg.trainer.get("ray") or {}
        address = options.get("address")
        if not isinstance(address, str) or not address:
            raise ConfigError("trainer.ray.address", address, "local or a running Ray "
                              "cluster's address (host:port, auto)")  # fmt: skip
        check_number("trainer.ray.cpus_per_worker", options.get("cpus_per_worker"), 0,
                     low_open=True)  # fmt: skip

    def _make_envs(self) -> None:
        cfg, t = self.cfg, self.cfg.trainer
        check_targets(cfg.env, "env")
        self.env = instantiate(cfg.env, batch_size=[t.num_envs], seed=cfg.seed, device=cfg.device)
        self.eval_env = instantiate(
            cfg.env, batch_size=[t.eval_episodes], seed=cfg.seed + 1, device=cfg.device
        )

    def _stagger_groups(self) -> list[Tensor]:
        """The env ids to reset after each of the first iterations so that the envs' episodes
        are spread evenly over the horizon (``trainer.stagger``); empty when off.

        All envs start together; with ``G = num_envs T / frames_per_batch`` batches to an
        episode, a batch would otherwise hold the same ``T / G`` slots of every episode, and
        each update would see one phase of the episode only. Resetting group ``k`` of ``G``
        equal groups after iteration ``k + 1`` (``k < G - 1``; their first episode is cut short,
        bootstrapped by the critic) leaves every batch with all phases. ``T`` is the env's
        ``max_episode_steps``; envs without one are left alone (gymnasium tasks whose episodes
        end early fall out of step by themselves).
        """
        t = self.cfg.trainer
        horizon = getattr(self.env, "max_episode_steps", None)
        if not t.get("stagger", False) or horizon is None:
            return []
        span = t.num_envs * horizon
        if span % t.frames_per_batch or t.num_envs % (span // t.frames_per_batch):
            raise ValueError(
                f"trainer.stagger=true needs episodes of a fixed length T and num_envs * T a "
                f"multiple of frames_per_batch whose quotient G divides num_envs: got "
                f"num_envs={t.num_envs}, T={horizon}, frames_per_batch={t.frames_per_batch}"
            )
        groups = torch.arange(t.num_envs).chunk(span // t.frames_per_batch)
        return list(groups[:-1])

    @property
    def multi_process(self) -> bool:
        """Whether the envs are stepped in worker processes (``trainer.collector``)."""
        return self.cfg.trainer.get("collector", "single") != "single"

    def _make_collector(self) -> None:
        """``trainer.collector=single``: one collector over the run's batched env (its in-flight
        episodes go into the checkpoint). ``multi_sync``: TorchRL's ``MultiSyncCollector`` over
        ``trainer.workers`` processes (:func:`multi_sync_collector`), each stepping
        ``num_envs / workers`` envs seeded apart, its torch seeded with their seed; a batch is
        their steps concatenated (the same ``[num_envs, T]`` layout), and the policy's weights
        and buffers (exploration noise included) are sent to the workers after every update.
        ``ray``: the same with ``trainer.workers`` Ray actors (:func:`ray_collector`,
        ``trainer.ray``), whose stacked batches :meth:`_batches` lays out as ``[num_envs, T]``.
        A resumed multi-process run starts its envs' episodes afresh."""
        t = self.cfg.trainer
        batches = max(-(-(t.total_frames - self.frames) // t.frames_per_batch), 1)
        per_iteration = self.agent.batches_per_iteration  # whole iterations after a warm start
        batches = -(-batches // per_iteration) * per_iteration
        compiled = bool(t.get("compile_policy", False)) and self.agent.compile_policy()
        common = dict(frames_per_batch=t.frames_per_batch,
                      total_frames=batches * t.frames_per_batch, device=self.cfg.device,
                      auto_register_policy_transforms=False,
                      compile_policy=True if compiled else None)  # fmt: skip
        if not self.multi_process:  # no ("collector", "traj_ids"): nothing reads it (-10% a step)
            self.collector = Collector(self.env, self.agent.policy, track_traj_ids=False, **common)
            return
        seeds = [self.cfg.seed + (w + 1) * WORKER_SEED_STRIDE for w in range(t.workers)]
        factories = [functools.partial(collection_env, self.cfg.env, t.num_envs // t.workers,
                                       s, self.cfg.device) for s in seeds]  # fmt: skip
        if t.collector == "ray":
            self.collector = ray_collector(factories, self.agent.policy, seeds=seeds,
                                           **t.ray, **common)  # fmt: skip
            return
        self.collector = multi_sync_collector(factories, self.agent.policy, seeds=seeds, **common)

    def _make_logger(self, checkpoint: dict[str, Any] | None) -> None:
        lg = self.cfg.logger
        run_id = checkpoint["run_id"] if checkpoint else f"{int(time.time())}-{self.cfg.seed}"
        self.run_id = run_id
        backend = make_backend(
            lg.backend, self.run_dir, exp_name=lg.get("name") or self.run_dir.name,
            config=self._plain_config(), project=lg.get("project", "uav_torchrl"),
            mode=lg.get("mode", "offline"), run_id=run_id, group=lg.get("group"),
        )  # fmt: skip
        rows = (
            read_rows(self.run_dir / "metrics.csv", checkpoint["iteration"]) if checkpoint else []
        )
        self.logger = MetricsLogger(self.run_dir, backend, rows)

    def _restore_progress(self, checkpoint: dict[str, Any]) -> None:
        self.iteration, self.frames = checkpoint["iteration"], checkpoint["frames"]
        try:
            self.agent.load_checkpoint_state(checkpoint["agent"])
        except (RuntimeError, KeyError, ValueError) as err:
            raise CheckpointError(f"{self.ckpt_path} does not fit this agent: {err}") from err

    def _restore_episodes(self, checkpoint: dict[str, Any]) -> None:
        """Puts the in-flight episodes of a checkpoint back: the UAV env's state and the
        collector's next input (observation, running returns, step counts), so that a run
        resumed mid-episode collects what the uninterrupted run would have. Checkpoints
        without them (gymnasium envs, older runs) restart the envs, and the stagger with them."""
        carrier = checkpoint.get("carrier")
        if carrier is None or "env_state" not in checkpoint:
            self._start_iteration = self.iteration
            return
        try:
            self.env.set_state(checkpoint["env_state"])
            current = self.collector._carrier
            saved = TensorDict.from_dict(carrier, batch_size=current.batch_size)
            keys = list(current.keys(True, True))  # what the next step reads (the rest is
            missing = [str(k) for k in keys if k not in saved.keys(True, True)]  # rewritten)
            if missing:
                raise ValueError(f"the checkpoint's collector input lacks {missing}")
            current.update(saved.select(*keys).to(current.device))
            running = checkpoint.get("episode_returns")
            if running is None and "episode_reward" in saved:  # RewardSum's, before
                running = saved.get("episode_reward")
            if running is not None:
                self._returns.load_state_dict(running)
        except (ValueError, RuntimeError) as err:
            raise CheckpointError(
                f"{self.ckpt_path}: the in-flight episodes do not fit: {err}"
            ) from err

    def _plain_config(self) -> dict[str, Any]:
        return OmegaConf.to_container(self.cfg, resolve=True)  # type: ignore[return-value]

    # -- loop -------------------------------------------------------------------------------------
    def run(self) -> dict[str, Any] | None:
        """Trains until ``trainer.total_frames``, then evaluates, writes ``eval.json`` and returns
        that report. A stop signal ends the run after the current iteration with a checkpoint
        and returns None (:attr:`stopped_by` is the signal); a non-finite policy or loss raises
        :class:`~uav_torchrl.errors.TrainingDivergedError`, keeping the last good checkpoint; a
        collector's worker that died raises :class:`~uav_torchrl.errors.WorkerLostError` after a
        checkpoint of the last complete iteration."""
        t = self.cfg.trainer
        shown = t.get("progress", True) and sys.stderr.isatty()  # in a file: the lines alone
        bar = tqdm(total=t.total_frames, initial=self.frames, disable=not shown, unit="frames",
                   dynamic_ncols=True)  # fmt: skip
        if self.iteration == 0 and not self.logger.rows:
            if self.agent.pretraining_frames:  # the warm-started policy, at its frames
                self.logger.log(self.frames, 0, {**self.agent.pretraining_metrics,
                                                 **self._evaluate(prefix="eval/")})  # fmt: skip
            elif t.get("eval_at_start", False):
                self.logger.log(0, 0, self._evaluate(prefix="eval/"))  # the policy before training
        self._time["since"] = time.perf_counter()
        start = time.perf_counter()
        above_bar = logging_redirect_tqdm() if shown else nullcontext()
        try:
            stopping = ray_worker_errors(lambda: self.stopped_by is not None)
            with self._stop_signals(), above_bar, stopping:
                for batch in self._batches() if self.frames < t.total_frames else ():
                    self._time["collect"] += time.perf_counter() - self._time.pop("since")
                    done = self._consume(batch, start, bar)
                    if done and (self.stopped_by is not None or self.frames >= t.total_frames):
                        break
                    self._time["since"] = time.perf_counter()
            bar.close()
            if self._good_iteration != self.iteration:
                self._checkpoint()
            return None if self.stopped_by is not None else self._final_report()
        except WorkerLostError as err:  # the iterations done are kept; new workers resume it
            if self._good_iteration != self.iteration:
                self._checkpoint()
            raise WorkerLostError(
                f"{err}; the run stopped with a checkpoint of iteration {self.iteration} "
                f"({self.frames} frames): resume={self.run_dir} continues it with new workers"
            ) from None
        finally:
            bar.close()
            self.collector.shutdown()
            self.logger.close()

    def _batches(self) -> Iterator[TensorDictBase]:
        """The collector's batches as ``[num_envs, T]``, the single collector's layout
        (``RayCollector`` stacks its workers' as ``[workers, envs, T]``)."""
        for batch in self.collector:
            yield batch.reshape(-1, batch.shape[-1]) if batch.ndim > 2 else batch

    def _consume(self, batch: TensorDictBase, start: float, bar: tqdm) -> bool:
        """Gives a collected batch to the agent; when that completes an iteration: check →
        evaluate → log → checkpoint. Returns whether an iteration was completed."""
        t = self.cfg.trainer
        self.frames += batch.numel()
        self._ended = self._returns.consume(batch)  # every batch: episodes span batches
        since_start = self.iteration - self._start_iteration
        if since_start < len(self._stagger):
            self.collector.reset(index=self._stagger[since_start])
            self._returns.reset(self._stagger[since_start])
        tick = time.perf_counter()
        try:
            update = self.agent.update(batch)
        except TrainingDivergedError as err:  # a loss term (the agent's message names it)
            raise TrainingDivergedError(self._diverged([str(err)], self.iteration + 1)) from err
        self._time["update"] += time.perf_counter() - tick
        bar.update(batch.numel())
        if update is None:  # the agent needs more batches for this iteration
            self._sync_workers()
            return False
        self.iteration += 1
        metrics = {**self._train_metrics(batch), **update}
        self._check_finite(metrics)
        if self.iteration % t.eval_interval == 0:
            metrics.update(self._evaluate(prefix="eval/"))
        metrics["time/elapsed"] = time.perf_counter() - start
        metrics["time/fps"] = self.frames / max(metrics["time/elapsed"], 1e-9)
        for part in ("collect", "update"):
            metrics[f"time/{part}"], self._time[part] = self._time[part], 0.0
        self.logger.log(self.frames, self.iteration, metrics)
        shown = {k.split("/")[1]: f"{metrics[k]:.3g}" for k in ("train/return", "eval/cost")
                 if k in metrics}  # fmt: skip
        bar.set_postfix(shown)
        if self.iteration % t.eval_interval == 0:
            self._progress_line(metrics)
        if (self.stopped_by is not None or self.iteration % t.checkpoint_interval == 0
                or self.iteration in self._kept):  # fmt: skip
            self._checkpoint()
        self._sync_workers()
        return True

    def _sync_workers(self) -> None:
        """A multi-process collector's workers get the policy's new weights (and exploration
        state) before they collect again; a Ray worker that died is found first, at once
        (:func:`check_workers_alive`), rather than by the weight sync's time-out."""
        if self.multi_process:
            tick = time.perf_counter()
            check_workers_alive(self.collector)
            self.collector.update_policy_weights_()
            self._time["update"] += time.perf_counter() - tick

    def _progress_line(self, metrics: dict[str, float]) -> None:
        """One log line of an evaluation: ``iteration 10, 20000/300000 frames, 35 s: eval/cost
        1400.2, train/return -1500.3``."""
        keys = ("eval/cost", "eval/return", "train/return")
        values = ", ".join(f"{k} {metrics[k]:.1f}" for k in keys if k in metrics)
        log.info("iteration %d, %d/%d frames, %.0f s: %s", self.iteration, self.frames,
                 self.cfg.trainer.total_frames, metrics["time/elapsed"], values)  # fmt: skip

    def _check_finite(self, metrics: dict[str, float]) -> None:
        """Stops the run before anything of a non-finite update is logged or checkpointed; a
        metric that is not a number is the agent's error (one line naming it)."""
        for key, value in metrics.items():
            if not isinstance(value, numbers.Real):
                raise ComponentError(f"agent._target_={self.cfg.agent.get('_target_')}: its "
                                     f"update returned {key}={value!r}, not a number (metrics "
                                     "are logged as numbers: float(...))")  # fmt: skip
        losses = {k: v for k, v in metrics.items() if k.startswith("loss/") and k not in MAY_BE_NAN}
        bad = [k for k, v in losses.items() if not math.isfinite(v)]
        loss = OmegaConf.select(self.cfg, "agent.loss._target_", default=None)
        if bad and loss is not None:
            bad[-1] += f" (from agent.loss._target_={loss})"
        params = [p.detach().reshape(-1) for p in self.agent.parameters()]
        if params and not bool(torch.cat(params).isfinite().all()):
            bad.insert(0, "the agent's parameters")
        if bad:
            raise TrainingDivergedError(self._diverged(bad, self.iteration))

    def _diverged(self, bad: list[str], iteration: int) -> str:
        kept = (
            f"the last good checkpoint, {self.ckpt_path} (iteration {self._good_iteration}), is "
            f"kept: resume={self.run_dir} continues from it"
            if self._good_iteration is not None
            else "no checkpoint had been written"
        )
        return (
            f"training turned non-finite at iteration {iteration} ({self.frames} frames): "
            f"{', '.join(bad)}; nothing of this iteration was saved and {kept} (a smaller step, "
            "e.g. agent.loss.max_kl or the learning rates, may avoid it)"
        )

    def _train_metrics(self, batch: TensorDictBase) -> dict[str, float]:
        nxt = batch.get("next")
        done = nxt.get(K.DONE).squeeze(-1)
        out = {"train/reward": nxt.get(K.REWARD).mean().item(), "train/episodes": float(done.sum())}
        if done.any():
            ret = self._ended.mean().item()
            out["train/return"] = ret
            if ("state", "aoi") in nxt.keys(True):
                out["train/cost"] = -ret
        if ("state", "aoi") in nxt.keys(True):
            mask = nxt.get(K.SENSOR_MASK).float()
            out["env/avg_aoi"] = ((nxt.get(K.AOI) * mask).sum() / mask.sum()).item()
            out["env/avg_energy"] = nxt.get(K.INFO_ENERGY).mean().item()
            out["env/restoring_frac"] = nxt.get(K.INFO_RESTORING).float().mean().item()
        return out

    def _evaluate(self, prefix: str) -> dict[str, float]:
        self.eval_env.set_seed(self.cfg.seed + 1)  # the same evaluation episodes every time
        stats = self._evaluation_stats()
        return {f"{prefix}{name}": s["mean"] for name, s in stats.items()}

    def _evaluation_stats(self) -> dict[str, dict[str, float]]:
        return self.agent.evaluate(self.eval_env, self.cfg.trainer.eval_episodes)

    def _final_report(self) -> dict[str, Any]:
        self.eval_env.set_seed(self.cfg.seed + 1)
        stats = self._evaluation_stats()
        env_cfg = getattr(self.eval_env, "config", None)
        env = env_cfg.to_dict() if env_cfg is not None else self._plain_config()["env"]
        report = evaluation_report(self.name, self.cfg.trainer.eval_episodes, stats, env)
        report.update({"checkpoint": str(self.ckpt_path), "frames": self.frames})
        write_whole(self.run_dir / "eval.json", json.dumps(report, indent=2))  # existing= reads it
        return report

    def _checkpoint(self) -> None:
        payload = {
            "iteration": self.iteration, "frames": self.frames, "run_id": self.run_id,
            "name": self.name,
            "agent": self.agent.checkpoint_state(), "rng": rng_state(),
            "config": self._plain_config(),
        }  # fmt: skip
        if self.choices is not None:
            payload["choices"] = dict(self.choices)
        if isinstance(self.env, UAVDataCollectionEnv) and not self.multi_process:
            payload["env_rng"] = self.env.get_rng_state()
            payload["env_state"] = self.env.get_state()  # the in-flight episodes
            payload["carrier"] = self.collector._carrier.to_dict()
            payload["episode_returns"] = self._returns.state_dict()
        save_checkpoint(self.ckpt_path, payload)
        if self.iteration in self._kept:  # a point of a budget curve (trainer.keep_checkpoints)
            shutil.copyfile(self.ckpt_path, kept_checkpoint(self.run_dir, self.iteration))
        self._good_iteration = self.iteration

    @contextmanager
    def _stop_signals(self):
        """SIGINT/SIGTERM (and SIGUSR2, which submitit has Slurm send ``signal_delay_s`` before
        a job's time limit) finish the current iteration, checkpoint and stop; a second one
        exits."""

        def handler(signum, frame):
            if self.stopped_by is not None:
                raise KeyboardInterrupt
            self.stopped_by = signum

        stops = (signal.SIGINT, signal.SIGTERM, signal.SIGUSR2)
        previous = {s: signal.signal(s, handler) for s in stops}
        try:
            yield
        finally:
            for s, h in previous.items():
                signal.signal(s, h)
