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
from uav_torchrl.bench import floors
from uav_torchrl.cli import CONF_DIR
from uav_torchrl.components import make_agent
from uav_torchrl.envs import UAVDataCollectionEnv
from uav_torchrl.meta.adaptation import per_env

# issue 29: a meta-iteration within 18 forward+backward passes' time, first order >= 2x faster
TARGETS = {"vectorized_speedup": 5.0, "passes_time": 18.0, "first_order_speedup": 2.0,
           "part_ratio": 1.3}  # fmt: skip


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
            out["critic_floor_s"] = _critic_floor(agent, repeats)
            out.update(_parts(agent, repeats))
    out["sample_per_task_s"] = _per_task_sampling(agent, repeats)
    out["forward_backward_s"] = fb = _forward_backward(agent, repeats)
    out["vectorized_speedup"] = out["sample_per_task_s"] / out["sample_vectorized_s"]
    out["floor_s"] = out["passes_second_order"] * fb
    out["floor_ratio"] = out["iteration_second_order_s"] / out["floor_s"]
    for order in ("second_order", "first_order"):  # the iteration in passes' time
        out[f"iteration_{order}_passes_time"] = out[f"iteration_{order}_s"] / fb
    # the actor's gradient math alone: the iteration less its sampling and the critic's fit
    math_s = out["iteration_second_order_s"] - 2 * out["sample_vectorized_s"] - out["critic_s"]
    out["floor_ratio_math"] = math_s / out["floor_s"]
    out["first_order_speedup"] = out["iteration_second_order_s"] / out["iteration_first_order_s"]
    out["inner_floor_s"] = out["inner_passes"] * fb
    out["outer_floor_s"] = out["outer_passes"] * fb
    out["outer_math_s"] = out["outer_s"] - out["critic_s"]  # update() also fits the critic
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
    act = floors.task_act(agent.maml, agent.policy, env)
    floors.slot_loop(env, act, 2)  # compiles the floor's network
    out = {
        "sample_vectorized_s": _median(sample, repeats),
        "sample_floor_s": _median(lambda: floors.slot_loop(env, act, horizon), repeats),
    }

    def inner() -> None:
        agent._start_iteration()
        agent.update(pre)

    before = agent.maml.passes
    out["inner_s"] = _median(inner, repeats)
    out["inner_passes"] = (agent.maml.passes - before) / repeats
    post = sample()
    times, passes = [], []
    for _ in range(repeats):
        inner()
        start, before = time.perf_counter(), agent.maml.passes
        agent.update(post)
        times.append(time.perf_counter() - start)
        passes.append(agent.maml.passes - before)
    out["outer_s"], out["outer_passes"] = statistics.median(times), statistics.median(passes)
    return out


def _critic_floor(agent: MLCADRL, repeats: int) -> float:
    """The critic's regression of a meta-iteration (both phases' rows, ``critic_epochs``) with
    the gradients written out and one fused Adam call a step (the agent's Adam is fused)."""
    net = agent.critic.module
    rows = 2 * agent.env.num_envs * agent.env.max_episode_steps
    inputs = torch.randn(rows, agent.env.observation_spec["observation"].shape[-1])
    target = torch.randn(rows, 1)
    state = floors.adam_state(net)

    def fit() -> None:
        for _ in range(agent.critic_epochs):
            floors.critic_steps(net, state, inputs, target, agent.minibatch_size)

    return _median(fit, repeats)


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
    fb = r["forward_backward_s"]

    def row(what: str, part: float, floor: float, how: str) -> str:
        return f"| {what} | {part:.3f} s | {floor:.3f} s ({how}) | {part / floor:.2f}x |"

    rows = [
        row("sampling a phase (one batched env, one vmap-ed call a step)",
            r["sample_vectorized_s"], r["sample_floor_s"],
            "the C++ slot, the network vmap-ed on tensors, heads sampled by hand"),
        row("inner step (GAE, vmap-ed inner gradients with their graph)", r["inner_s"],
            r["inner_floor_s"], f"{r['inner_passes']:.1f} passes"),
        row("outer step, second order (meta-gradient, CG, line search)", r["outer_math_s"],
            r["outer_floor_s"], f"{r['outer_passes']:.1f} passes"),
        row("the critic's regression (both phases' rows, 3 epochs of 64-row Adam steps)",
            r["critic_s"], r["critic_floor_s"], "gradients written out, one fused Adam call"),
    ]  # fmt: skip
    verdicts = [
        ("vectorised sampling >= 5x per task", r["vectorized_speedup"] >= t["vectorized_speedup"],
         f"{r['vectorized_speedup']:.1f}x ({r['sample_per_task_s']:.3f} s per task)"),
        (f"second order within {t['passes_time']:g} passes' time",
         r["iteration_second_order_passes_time"] <= t["passes_time"],
         f"{r['iteration_second_order_s']:.2f} s = "
         f"{r['iteration_second_order_passes_time']:.1f} passes of {fb:.3f} s; "
         f"{r['passes_second_order']:.1f} passes counted"),
        (f"first order >= {t['first_order_speedup']:g}x faster than second order",
         r["first_order_speedup"] >= t["first_order_speedup"],
         f"{r['first_order_speedup']:.2f}x ({r['iteration_first_order_s']:.2f} s = "
         f"{r['iteration_first_order_passes_time']:.1f} passes; "
         f"{r['passes_first_order']:.1f} counted)"),
    ]  # fmt: skip
    lines = [
        f"Measured on {machine}.", "", f"Command: `{command}`", "",
        f"One pass: a forward+backward of the actor on a phase's samples, {fb:.3f} s.", "",
        "| part | time | floor | ratio |", "|---|---:|---:|---:|", *rows, "",
        f"Meta-iteration: second order {r['iteration_second_order_s']:.3f} s, first order "
        f"{r['iteration_first_order_s']:.3f} s.", "", "Targets:",
    ]  # fmt: skip
    lines += [
        f"- {name}: **{'met' if ok else 'NOT met'}** ({value})" for name, ok, value in verdicts
    ]
    return "\n".join(lines)
