"""MLCADRL's cost at the paper's sizes (I 15, K 5, T 100, a 3 x 256 trunk, CG 10): sampling a
phase's ``I x K`` trajectories vectorised and per task, the inner step, the outer step, whole
meta-iterations in second and first order, and the floor: one forward+backward of the actor on
a phase's samples, with the count of such passes per meta-iteration (``MAML.passes``)."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from uav_torchrl.agents.mlcadrl import MLCADRL
from uav_torchrl.cli import CONF_DIR
from uav_torchrl.components import make_agent
from uav_torchrl.envs import UAVDataCollectionEnv
from uav_torchrl.meta.adaptation import per_env

TARGETS = {"vectorized_speedup": 5.0, "floor_ratio": 1.5, "second_order_s": 6.0,
           "first_order_speedup": 3.0}  # fmt: skip


def _median(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _agent(first_order: bool, tasks: int, trajectories: int, device: str) -> MLCADRL:
    """The ``agent=mlcadrl`` config's agent (the paper's sizes by default) on its env."""
    overrides = [
        "agent=mlcadrl",
        f"agent.first_order={first_order}",
        f"device={device}",
        f"agent.tasks_per_iteration={tasks}",
        f"agent.trajectories={trajectories}",
    ]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=overrides)
    env = instantiate(cfg.env, batch_size=[cfg.trainer.num_envs], seed=0, device=device)
    agent = make_agent(cfg.agent, env=env, device=device)
    if cfg.trainer.compile_policy:  # as the trainer does (agent_budget/mlcadrl_default.yaml)
        agent.compile_policy()
    return agent


def run(tasks: int = 15, trajectories: int = 5, repeats: int = 3, device: str = "cpu") -> dict:
    """Every measurement (medians of ``repeats``, seconds) and the derived ratios."""
    torch.manual_seed(0)
    out: dict[str, float] = {}
    iteration = {}
    for first_order in (False, True):
        agent = _agent(first_order, tasks, trajectories, device)
        env, policy, horizon = agent.env, agent.policy, agent.env.max_episode_steps

        def meta_iteration(agent=agent, env=env, policy=policy, horizon=horizon) -> None:
            for _ in range(agent.batches_per_iteration):
                with torch.no_grad():
                    batch = env.rollout(horizon, policy, break_when_any_done=False)
                agent.update(batch)

        meta_iteration()  # warm-up
        agent.maml.passes = 0.0
        critic = _timed(agent, "_fit_critic")
        iteration[first_order] = _median(meta_iteration, repeats)
        passes = agent.maml.passes / repeats
        name = "first_order" if first_order else "second_order"
        out[f"iteration_{name}_s"] = iteration[first_order]
        out[f"passes_{name}"] = passes
        if not first_order:
            out["critic_s"] = statistics.median(critic)
            out.update(_parts(agent, repeats))
    out["sample_per_task_s"] = _per_task_sampling(agent, repeats)
    out["forward_backward_s"] = _forward_backward(agent, repeats)
    out["vectorized_speedup"] = out["sample_per_task_s"] / out["sample_vectorized_s"]
    out["floor_s"] = out["passes_second_order"] * out["forward_backward_s"]
    out["floor_ratio"] = out["iteration_second_order_s"] / out["floor_s"]
    # the actor's gradient math alone: the iteration less its sampling and the critic's fit
    math_s = out["iteration_second_order_s"] - 2 * out["sample_vectorized_s"] - out["critic_s"]
    out["floor_ratio_math"] = math_s / out["floor_s"]
    out["first_order_speedup"] = out["iteration_second_order_s"] / out["iteration_first_order_s"]
    return out


def _timed(agent: MLCADRL, method: str) -> list[float]:
    """Wraps ``agent.<method>`` so that every call's seconds are appended to the list."""
    times: list[float] = []
    inner = getattr(agent, method)

    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            times.append(time.perf_counter() - start)

    setattr(agent, method, wrapper)
    return times


def _parts(agent: MLCADRL, repeats: int) -> dict[str, float]:
    """Sampling one phase (vectorised), the inner step and the outer step, apart."""
    env, horizon = agent.env, agent.env.max_episode_steps

    def sample():
        with torch.no_grad():
            return env.rollout(horizon, agent.policy, break_when_any_done=False)

    pre = sample()
    out = {"sample_vectorized_s": _median(sample, repeats)}

    def inner() -> None:
        agent._start_iteration()
        agent.update(pre)

    out["inner_s"] = _median(inner, repeats)
    post = sample()
    times = []
    for _ in range(repeats):
        inner()
        start = time.perf_counter()
        agent.update(post)
        times.append(time.perf_counter() - start)
    out["outer_s"] = statistics.median(times)
    return out


def _per_task_sampling(agent: MLCADRL, repeats: int) -> float:
    """The same phase as one env of ``K`` envs and one policy call per step for each task in
    turn (the actor on each task alone)."""
    n, k = agent.n_tasks, agent.trajectories
    envs = []
    for i in range(n):
        env = UAVDataCollectionEnv(agent.env.config, batch_size=[k], seed=i,
                                   device=agent.env.device, kernel=agent.env.kernel)  # fmt: skip
        env.set_tasks(per_env(agent.sampler.sample(1), k))
        envs.append(env)
    horizon = agent.env.max_episode_steps

    def sample() -> None:
        with torch.no_grad():
            for env in envs:
                env.rollout(horizon, agent.actor, break_when_any_done=False)

    sample()
    return _median(sample, repeats)


def _forward_backward(agent: MLCADRL, repeats: int) -> float:
    """One forward+backward of the actor (its REINFORCE loss, one set of parameters) on the
    ``I K T`` samples of a phase."""
    env, horizon = agent.env, agent.env.max_episode_steps
    with torch.no_grad():
        batch = env.rollout(horizon, agent.actor, break_when_any_done=False).reshape(-1)
    actor = agent.actor
    params = [p for p in actor.parameters() if p.requires_grad]
    advantage = torch.randn(batch.numel(), device=batch.device)

    def step() -> None:
        dist = actor.get_dist(batch)
        log_prob = sum(dist.log_prob(batch).values(include_nested=True, leaves_only=True))
        torch.autograd.grad(-(log_prob * advantage).mean(), params)

    step()
    return _median(step, repeats)


def markdown(results: dict, command: str, machine: str) -> str:
    """The benchmarks.md section of a :func:`run`."""
    r, t = results, TARGETS
    rows = [
        ("sampling a phase, vectorised (one batched env, one vmap-ed call a step)",
         f"{r['sample_vectorized_s']:.3f} s"),
        ("sampling a phase, per task (15 envs of 5, the actor per task)",
         f"{r['sample_per_task_s']:.3f} s"),
        ("inner step (baseline fit, GAE, vmapped inner gradients with their graph)",
         f"{r['inner_s']:.3f} s"),
        ("outer step, second order (meta-gradient, CG 10, line search; with the critic's fit)",
         f"{r['outer_s']:.3f} s"),
        ("the critic's regression in it (3 epochs of minibatches of 64 over 15000 rows)",
         f"{r['critic_s']:.3f} s"),
        ("meta-iteration, second order", f"{r['iteration_second_order_s']:.3f} s"),
        ("meta-iteration, first order", f"{r['iteration_first_order_s']:.3f} s"),
        ("forward+backward of the actor on a phase's samples",
         f"{r['forward_backward_s']:.3f} s"),
        ("passes per meta-iteration, second order / first order",
         f"{r['passes_second_order']:.1f} / {r['passes_first_order']:.1f}"),
    ]  # fmt: skip
    verdicts = [
        ("vectorised sampling >= 5x per task", r["vectorized_speedup"] >= t["vectorized_speedup"],
         f"{r['vectorized_speedup']:.1f}x"),
        ("second order within 1.5x of passes x forward_backward",
         r["floor_ratio"] <= t["floor_ratio"],
         f"{r['floor_ratio']:.2f}x of {r['floor_s']:.2f} s; without the two phases' sampling "
         f"and the critic's fit {r['floor_ratio_math']:.2f}x"),
        ("second order under 6 s", r["iteration_second_order_s"] < t["second_order_s"],
         f"{r['iteration_second_order_s']:.2f} s"),
        ("first order >= 3x faster than second order",
         r["first_order_speedup"] >= t["first_order_speedup"],
         f"{r['first_order_speedup']:.2f}x"),
    ]  # fmt: skip
    lines = [f"Measured on {machine}.", "", f"Command: `{command}`", "", "| what | time |",
             "|---|---:|", *[f"| {a} | {b} |" for a, b in rows], "", "Targets:"]  # fmt: skip
    lines += [
        f"- {name}: **{'met' if ok else 'NOT met'}** ({value})" for name, ok, value in verdicts
    ]
    return "\n".join(lines)
