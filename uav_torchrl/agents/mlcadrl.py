"""MLCADRL (paper IV-B.2, Algorithm 2): MAML over tasks around CADRL's actor.

A meta-iteration is ``inner_steps + 1`` collected batches (phases) of the same ``I`` tasks, each
task on ``K`` envs of one batched env: the pre-adaptation phase with the meta-parameters
``theta``, an inner REINFORCE step per task, ..., the post-adaptation phase with the adapted
parameters ``theta_i``, then the outer TRPO step (:class:`~uav_torchrl.meta.MetaTRPO`). The
trainer's collector runs the phases; :meth:`MLCADRL.update` returns None until the last phase of
an iteration. The next iteration's tasks are set while the second-to-last phase is consumed:
the collector resets the envs at the end of each batch, before the agent sees it, so a task set
then is in play one batch later.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.envs import EnvBase

from uav_torchrl.agents.base import Agent
from uav_torchrl.agents.cadrl import CADRL
from uav_torchrl.agents.warm_start import run_warm_start
from uav_torchrl.components import build
from uav_torchrl.envs import Task, TaskSampler, UAVDataCollectionEnv, UAVEnvConfig
from uav_torchrl.envs import keys as K
from uav_torchrl.errors import ConfigError, check_bool, check_choice, check_number, config_scope
from uav_torchrl.meta import MAML, Adaptation, Batch, MetaTRPO, TaskPolicy
from uav_torchrl.meta.adaptation import (
    adaptation_curve,
    adaptation_seed,
    per_env,
    phase_batch,
)
from uav_torchrl.meta.trpo import SKIPS
from uav_torchrl.modules import as_critic, make_critic
from uav_torchrl.objectives import fit_critic

log = logging.getLogger(__name__)
SKIP_WARNING = 0.05  # warn when a run skips more than this share of its outer steps


class MLCADRL(Agent):
    """The meta-learning agent (``agent=mlcadrl``).

    Args:
        env: the training env, ``I K`` envs (``trainer.num_envs``), padded to the largest task.
        actor, critic: CADRL's actor options and critic component (the critic is the
            baseline of ``baseline=critic``; see :class:`~uav_torchrl.agents.cadrl.CADRL`).
        tasks: the meta-training task distribution: ``n_min``, ``n_max`` (sensor counts,
            uniform), optional ``sample_rate_range`` and ``solar_prob_range``, ``seed`` (SPEC 1.6).
        test_tasks: held-out tasks: ``count``, ``seed`` (their own stream), and the same range
            keys as ``tasks`` (default: the training distribution).
        tasks_per_iteration: ``I`` (paper 15). trajectories: ``K`` per task and phase (paper 5).
        alpha, inner_steps, first_order, vectorize: :class:`~uav_torchrl.meta.MAML`'s options.
        baseline: ``linear`` (MAML's feature baseline, fitted per task on its own trajectories)
            or ``critic`` (a shared ``ValueOperator`` regressed on every phase's GAE targets).
        normalize_advantage: standardise advantages over each task's rows.
        gamma, lmbda: GAE.
        outer: :class:`~uav_torchrl.meta.MetaTRPO`'s options.
        critic_lr, critic_epochs, minibatch_size: the critic's regression (``baseline=critic``).
        warm_start: the meta-policy cloned from the heuristic before meta-training
            (``agent=mlcadrl_warm``; as CADRL's ``warm_start``). None: no warm start.
        device: where the networks live.
    """

    def __init__(
        self, env: EnvBase, *, actor: dict | None = None, critic: dict | None = None,
        tasks: dict | None = None, test_tasks: dict | None = None, tasks_per_iteration: int = 15,
        trajectories: int = 5, alpha: float = 0.1, inner_steps: int = 1,
        first_order: bool = False, vectorize: bool = True, baseline: str = "critic",
        normalize_advantage: bool = True, gamma: float = 0.99, lmbda: float = 0.95,
        outer: dict | None = None, critic_lr: float = 1e-3, critic_epochs: int = 3,
        minibatch_size: int = 64, warm_start: dict | None = None,
        device: str | torch.device = "cpu",
    ) -> None:  # fmt: skip
        super().__init__()
        if not isinstance(env, UAVDataCollectionEnv):
            raise ValueError("agent=mlcadrl needs the UAV env (env=uav): its tasks are layouts")
        check_number("tasks_per_iteration", tasks_per_iteration, 1, integer=True)
        check_number("trajectories", trajectories, 1, integer=True)
        check_choice("baseline", baseline, ("linear", "critic"))
        check_bool("normalize_advantage", normalize_advantage)
        for name, value in (("gamma", gamma), ("lmbda", lmbda)):
            check_number(name, value, 0.0, 1.0)
        if env.num_envs != tasks_per_iteration * trajectories:
            raise ConfigError("trainer.num_envs", env.num_envs,
                              f"tasks_per_iteration x trajectories = "
                              f"{tasks_per_iteration * trajectories}")  # fmt: skip
        self.n_tasks, self.trajectories, self.baseline = tasks_per_iteration, trajectories, baseline
        self.gamma, self.lmbda, self.normalize = gamma, lmbda, normalize_advantage
        object.__setattr__(self, "env", env)  # a reference, not a submodule of the agent
        obs_dim = env.observation_spec[K.OBSERVATION].shape[-1]
        with config_scope("actor"):  # CADRL's actor; the per-sensor schedule head by default
            options = {"schedule_head": "auto", **(actor or {})}
            actor_module = CADRL._make_actor(env, obs_dim, K.SCHEDULE_MASK, options, device)
        self.maml = MAML(actor_module, alpha=alpha, inner_steps=inner_steps,
                         first_order=first_order, vectorize=vectorize)  # fmt: skip
        self.maml.set_phase_rows(env.num_envs * env.max_episode_steps)
        with config_scope("outer"):
            self.outer = MetaTRPO(**(outer or {}))
        self.critic = as_critic(build(critic, make_critic, "critic", observation_dim=obs_dim),
                                device)  # fmt: skip
        check_number("critic_lr", critic_lr, 0.0, low_open=True, high_open=True)
        check_number("critic_epochs", critic_epochs, 1, integer=True)
        check_number("minibatch_size", minibatch_size, 1, integer=True)
        # fused, as CADRL's: one kernel a step instead of a dozen per tensor (700 steps an
        # iteration); it rounds differently from the per-tensor Adam (docs/results.md measures it)
        fused = next(self.critic.parameters()).device.type in ("cpu", "cuda")
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=critic_lr,
                                                 fused=fused)  # fmt: skip
        self.critic_epochs, self.minibatch_size = critic_epochs, minibatch_size
        with config_scope("tasks"):
            self.sampler = TaskSampler.from_options(env.config, training_tasks(tasks))
        with config_scope("test_tasks"):
            self.test_tasks = held_out_tasks(env.config, tasks, test_tasks)
        env.set_tasks(per_env(self.sampler.sample(self.n_tasks), trajectories))
        # the collection policy shares the actor: not a submodule, so the state holds it once
        object.__setattr__(self, "_policy", TaskPolicy(self.maml.task_actor,
                                                       self.maml.expand(self.n_tasks)))  # fmt: skip
        self._adapt_envs: dict[int, UAVDataCollectionEnv] = {}
        self._outer_counts = {"iterations": 0.0, "accepted": 0.0, "skipped": 0.0,
                              "backtracks": 0.0}  # fmt: skip
        if warm_start is not None:
            self._warm_start(warm_start)
        self._start_iteration()

    def _warm_start(self, options: dict) -> None:
        """The meta-policy (theta) cloned from the heuristic and the critic fitted to its returns
        (:class:`~uav_torchrl.agents.warm_start.HeuristicWarmStart`), each round of
        demonstrations on new training tasks; then the first meta-iteration's tasks."""

        def new_tasks() -> None:
            self.env.set_tasks(per_env(self.sampler.sample(self.n_tasks), self.trajectories))

        run_warm_start(self, options, self.maml.actor, self.critic, self.env, self.gamma,
                       new_tasks)  # fmt: skip
        new_tasks()

    # -- the trainer's protocol ---------------------------------------------------------------
    @property
    def policy(self) -> nn.Module:
        return self._policy

    @property
    def steers_env(self) -> bool:
        return True

    @property
    def batches_per_iteration(self) -> int:
        return self.maml.inner_steps + 1

    def compile_policy(self) -> bool:
        """Compiles the tasks' vectorised forward for every call without gradients (sampling,
        evaluation, the outer line search: ``TaskActor.compile_without_grad``); the collector
        leaves the policy as it is (its sampling stays eager)."""
        self.maml.task_actor.compile_without_grad()
        return False

    @property
    def actor(self) -> nn.Module:
        """The meta-policy's actor (its parameters are ``theta``)."""
        return self.maml.actor

    def update(self, batch: TensorDictBase) -> dict[str, float] | None:
        """Consumes one phase ``[I K, T]``: an inner step, or (the last phase) the outer step."""
        tick = time.perf_counter()
        if self._phase:
            self._times["sample_adapted"] += tick - self._last_update
        phase, batch_ = self._phase, self._phase_batch(batch)
        if phase < self.maml.inner_steps:
            self._inner(batch_)
            self._times["inner"] += time.perf_counter() - tick
            self._last_update = time.perf_counter()
            return None
        metrics = {f"loss/{k}": v for k, v in self.outer.step(
            self.maml, self._adaptation, self._batches, batch_).items()}  # fmt: skip
        self._count_outer(metrics)
        metrics.update(self._fit_critic())
        self._times["outer"] = time.perf_counter() - tick
        metrics.update({
            "train/cost_pre": self._costs[0], "train/cost_post": self._costs[-1],
            "loss/inner": self._adaptation.losses[0].mean().item(),
            **{f"time/{k}": v for k, v in self._times.items()},
        })  # fmt: skip
        self._start_iteration()
        return metrics

    def setup_evaluation(self, env: EnvBase) -> None:
        """Puts the held-out tasks on the trainer's evaluation env, each on ``eval_episodes /
        count`` envs (the heuristics the trainer compares with play the same episodes)."""
        count = self.test_tasks.batch_size[0]
        if env.batch_size[0] % count:
            raise ConfigError("trainer.eval_episodes", env.batch_size[0],
                              f"a multiple of agent.test_tasks.count={count}")  # fmt: skip
        env.set_tasks(per_env(self.test_tasks, env.batch_size[0] // count))

    def evaluate(self, env: EnvBase, episodes: int) -> dict[str, dict[str, float]]:
        """The adapted policies on the held-out tasks of ``env`` (``inner_steps`` first-order
        inner steps on ``K`` fresh trajectories each, drawn from the adaptation stream of seed
        0 at every evaluation: :func:`~uav_torchrl.meta.adaptation.adaptation_seed`, apart from
        the trainer's evaluation and training seeds), with the unadapted meta-policy's cost as
        ``cost_unadapted``. ``env``'s batch sets the episodes (``episodes`` is the trainer's
        count of them)."""
        line = outer_summary(self._outer_counts)
        if line:  # the run's outer steps so far (the last evaluation: the whole run's)
            log.log(logging.WARNING if skipped_share(self._outer_counts) > SKIP_WARNING
                    else logging.INFO, line)  # fmt: skip
        curve, _ = self.meta_test(env, self.maml.inner_steps)
        stats = dict(curve[-1]["metrics"])
        stats["cost_unadapted"] = curve[0]["metrics"]["cost"]
        return stats

    def meta_test(self, env: EnvBase, steps: int,
                  tasks: Task | None = None) -> tuple[list[dict], TensorDictBase]:  # fmt: skip
        """:func:`~uav_torchrl.meta.adaptation.adaptation_curve` on ``tasks`` (default: the
        held-out tasks) with this agent's ``K`` and advantages; ``env`` plays the evaluation
        episodes (from its current random state at every step ``k``)."""
        tasks = self.test_tasks if tasks is None else tasks
        count = tasks.batch_size[0]
        if count not in self._adapt_envs:
            self._adapt_envs[count] = UAVDataCollectionEnv(
                self.env.config, batch_size=[count * self.trajectories],
                seed=adaptation_seed(0, 0, 0),
                device=self.env.device, kernel=self.env.kernel,
            )  # fmt: skip
        return adaptation_curve(
            self.maml, self._adapt_envs[count], env, tasks, trajectories=self.trajectories,
            steps=steps, gamma=self.gamma, lmbda=self.lmbda, values=self._values(),
            normalize=self.normalize,
        )  # fmt: skip

    def checkpoint_state(self) -> dict[str, Any]:
        return {
            "modules": self.state_dict(),  # the actor (theta) and the critic
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "sampler": self.sampler.generator.get_state(),
            "outer_counts": dict(self._outer_counts),
        }

    def load_checkpoint_state(self, state: dict[str, Any]) -> None:
        self.load_state_dict(state["modules"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.sampler.generator.set_state(state["sampler"])
        self._outer_counts.update(state.get("outer_counts", {}))  # absent before they were kept
        self._policy.set_params(self.maml.expand(self.n_tasks))

    # -- phases -------------------------------------------------------------------------------
    def _start_iteration(self) -> None:
        self._phase, self._adaptation, self._batches = 0, Adaptation(), []
        self._costs: list[float] = []
        self._targets: list[tuple[TensorDictBase, torch.Tensor]] = []
        self._times = {"inner": 0.0, "sample_adapted": 0.0, "outer": 0.0}
        self._last_update = time.perf_counter()
        self._policy.set_params(self.maml.expand(self.n_tasks))

    def _phase_batch(self, batch: TensorDictBase) -> Batch:
        steps = self.env.max_episode_steps
        if batch.batch_size != (self.env.num_envs, steps):
            raise ValueError(f"MLCADRL needs batches of one whole episode per env, "
                             f"[{self.env.num_envs}, {steps}]: got {list(batch.batch_size)} "
                             "(trainer.frames_per_batch = num_envs x env.horizon)")  # fmt: skip
        out, targets, costs = phase_batch(batch, self.n_tasks, self.maml, gamma=self.gamma,
                                          lmbda=self.lmbda, values=self._values(),
                                          normalize=self.normalize)  # fmt: skip
        self._costs.append(costs.mean().item())
        if self.baseline == "critic":
            self._targets.append((batch.get(K.OBSERVATION), targets))
        return out

    def _inner(self, batch: Batch) -> None:
        start = self.maml.expand(self.n_tasks) if self._phase == 0 else self._adaptation.final
        adapted = self.maml.inner_step(start, batch, self._adaptation,
                                       keep_graph=not self.maml.first_order)  # fmt: skip
        self._batches.append(batch)
        self._policy.set_params(adapted)
        if self._phase == self.maml.inner_steps - 1:  # in play after the post phase
            self.env.set_tasks(per_env(self.sampler.sample(self.n_tasks), self.trajectories))
        self._phase += 1

    def _count_outer(self, metrics: dict[str, float]) -> None:
        """Adds an outer step's outcome (its ``loss/`` metrics) to the run's counts."""
        c = self._outer_counts
        c["iterations"] += 1
        c["accepted"] += metrics["loss/accepted"]
        c["skipped"] += sum(metrics[f"loss/skipped_{reason}"] for reason in SKIPS)
        c["backtracks"] += metrics["loss/backtracks"]

    def _values(self):
        if self.baseline == "linear":
            return None
        net = self.critic.module
        return lambda observation: net(observation).squeeze(-1)

    def _fit_critic(self) -> dict[str, float]:
        if self.baseline != "critic":
            return {}
        inputs = torch.cat([o.reshape(-1, o.shape[-1]) for o, _ in self._targets])
        target = torch.cat([t.reshape(-1, 1) for _, t in self._targets])
        return fit_critic(self.critic.module, self.critic_optimizer, inputs, target,
                          self.critic_epochs, self.minibatch_size)  # fmt: skip


def skipped_share(counts: dict[str, float]) -> float:
    """The share of a run's outer steps skipped (no usable gradient or curvature)."""
    return counts["skipped"] / max(counts["iterations"], 1.0)


def outer_summary(counts: dict[str, float]) -> str:
    """One line on a run's outer TRPO steps (:meth:`MLCADRL._count_outer`'s counts); empty
    before the first."""
    n = counts["iterations"]
    if not n:
        return ""
    line = (f"outer TRPO steps over {n:.0f} meta-iterations: {counts['accepted']:.0f} accepted, "
            f"{counts['skipped']:g} skipped ({skipped_share(counts):.1%}: zero or non-finite "
            f"meta-gradient, or bad curvature), the rest rejected by the line search; "
            f"{counts['backtracks'] / n:.2f} backtracks a step on average")  # fmt: skip
    if skipped_share(counts) > SKIP_WARNING:
        line += f" (more than {SKIP_WARNING:.0%} skipped: check the advantages and the damping)"
    return line


# The task options' defaults (conf/agent/mlcadrl.yaml holds the same values).
TASKS = {"n_min": 10, "seed": 0}
TEST_TASKS = {"count": 10, "seed": 1000}


def training_tasks(tasks: dict | None) -> dict:
    """The meta-training task options (:meth:`TaskSampler.from_options`) with their defaults."""
    return {**TASKS, **(tasks or {})}


def held_out_tasks(config: UAVEnvConfig, tasks: dict | None, test_tasks: dict | None) -> Task:
    """The held-out tasks: ``count`` draws from their own ``seed``'s stream, of the training
    distribution unless ``test_tasks`` gives other ranges."""
    ranges = {k: v for k, v in training_tasks(tasks).items() if k != "seed"}
    options = {**ranges, **TEST_TASKS, **(test_tasks or {})}
    count = options.pop("count")
    check_number("count", count, 1, integer=True)
    return TaskSampler.from_options(config, options).sample(count)
