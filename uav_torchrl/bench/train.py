"""``python -m uav_torchrl.bench train``: the parts of a training iteration, each beside a
plain-torch floor doing the same arithmetic (:mod:`uav_torchrl.bench.floors`), timed interleaved
in one process (part, floor, part, floor, ...; medians).

- CADRL at the ``default`` (40 envs) and ``paper`` (100 envs) trainer settings, through the
  trainer's own objects (:class:`~uav_torchrl.training.experiment.Experiment`): collection of
  one batch, ``env.step`` with random actions, value estimation (GAE), the TRPO actor step, its
  Fisher set-up, the critic's regression, an evaluation and a checkpoint.
- MLCADRL's meta-iteration at the paper's sizes (:mod:`uav_torchrl.bench.meta`): sampling a
  phase, the inner step, the outer step, the critic, whole meta-iterations in both orders, in
  forward+backward passes of the actor on a phase's samples.

The floor of a gradient step that is not one fused formula (TRPO's actor step, MAML's steps) is
its passes: the forward+backward passes of the actor's network the step's arithmetic needs
(counted as :class:`~uav_torchrl.meta.MAML` counts them), times one such pass measured here.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir
from tensordict import TensorDictBase

from uav_torchrl.bench import floors
from uav_torchrl.cli import CONF_DIR
from uav_torchrl.envs import keys as K
from uav_torchrl.objectives import trpo
from uav_torchrl.objectives.trpo import TRPOLoss
from uav_torchrl.training import experiment
from uav_torchrl.training.experiment import Experiment

SETTINGS = ("default", "paper")
TARGET = 1.3  # a part's time over its floor


def interleaved(fns: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    """Every callable once a round, in turn, ``repeats`` rounds (after one warm-up round): the
    median seconds of each. Interleaving puts a part and its floor under the same load."""
    times: dict[str, list[float]] = {name: [] for name in fns}
    for round_ in range(repeats + 1):
        for name, fn in fns.items():
            start = time.perf_counter()
            fn()
            if round_:
                times[name].append(time.perf_counter() - start)
    return {name: statistics.median(t) for name, t in times.items()}


def ratio(part_s: float, floor_s: float, **extra: float) -> dict[str, float]:
    return {"part_s": part_s, "floor_s": floor_s, "ratio": part_s / floor_s, **extra}


PARTS = (
    "collection",
    "env.step (random actions)",
    "value estimation (GAE)",
    "actor step (TRPO)",
    "Fisher set-up (one problem)",
    "critic regression",
    "evaluation",
    "checkpoint",
)
FLOORS = {
    "collection": "the C++ slot with the compiled network on tensors, heads sampled by hand",
    "env.step (random actions)": "the C++ slot and its random draws",
    "value estimation (GAE)": "the critic on the two observation tensors, the recursion",
    "actor step (TRPO)": "its passes: gradient, Fisher set-up, CG products, line search",
    "Fisher set-up (one problem)": "one forward+backward of the Fisher rows",
    "critic regression": "gradients written out, one fused Adam call a step",
    "evaluation": "the C++ slot with the network on tensors at its modes",
    "checkpoint": "torch.save of the same payload",
}


def markdown(results: dict[str, dict], command: str, machine: str) -> str:
    """The CADRL tables (one per setting) of :func:`cadrl_parts` results."""
    lines = [f"Measured on {machine}.", "", f"Command: `{command}`", ""]
    for setting, parts in results.items():
        p = parts["_pass"]
        lines += [
            f"**`trainer={setting}`** (one pass: a forward+backward of the actor on the "
            f"batch's {p['rows']:.0f} rows, {p['batch_s']:.3f} s; on the "
            f"{p['fisher_rows']:.0f} Fisher rows, {p['fisher_rows_s']:.3f} s):", "",
            "| part | time | floor | ratio |", "|---|---:|---:|---:|",
        ]  # fmt: skip
        for name in PARTS:
            r = parts[name]
            mark = "" if r["ratio"] <= TARGET else " (above 1.3x)"
            lines.append(f"| {name} | {1000 * r['part_s']:.1f} ms | {1000 * r['floor_s']:.1f} ms"
                         f" ({FLOORS[name]}) | {r['ratio']:.2f}x{mark} |")  # fmt: skip
        lines.append("")
    return "\n".join(lines).rstrip()


def _experiment(setting: str, run_dir: Path) -> Experiment:
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=[f"trainer={setting}", "logger=none",
                                           "trainer.progress=false"])  # fmt: skip
    return Experiment(cfg, run_dir, name="cadrl")


def _act(actor, env, deterministic: bool = False, compiled: bool = False) -> floors.Act:
    """The floor's policy: the actor's network on tensors (compiled when the collector's policy
    is), its heads sampled by hand, or at their modes."""
    network = _network(actor)
    network = torch.compile(network, dynamic=False) if compiled else network
    bounds = env.full_action_spec_unbatched[K.MOVE]
    low, high = bounds.low, bounds.high

    def act(observation, mask):
        with torch.no_grad():
            loc, scale, schedule, offload = network(observation)
        if deterministic:
            return floors.mode_heads(loc, schedule, offload, mask, low, high)
        return floors.sample_heads(loc, scale, schedule, offload, mask, low, high)

    return act


def _checkpoint_payload(exp: Experiment) -> dict:
    """What :meth:`Experiment._checkpoint` saves (the checkpoint floor saves it as it is)."""
    captured, save = {}, experiment.save_checkpoint
    experiment.save_checkpoint = lambda path, payload: captured.update(payload=payload)
    try:
        exp._checkpoint()
    finally:
        experiment.save_checkpoint = save
    return captured["payload"]


def _network(actor) -> torch.nn.Module:
    """The actor's network (``observation -> loc, scale, schedule logits, offload logits``)."""
    return actor.module[0].module[0].module


def cadrl_parts(setting: str, repeats: int) -> dict[str, dict]:
    """Every part of a CADRL iteration at ``trainer=<setting>`` beside its floor."""
    with tempfile.TemporaryDirectory() as tmp:
        exp = _experiment(setting, Path(tmp))
        try:
            return _cadrl_parts(exp, repeats)
        finally:
            exp.collector.shutdown()


def _cadrl_parts(exp: Experiment, repeats: int) -> dict[str, dict]:
    rule, env, agent = exp.agent.rule, exp.env, exp.agent
    loss: TRPOLoss = rule.loss
    batches = iter(exp.collector)
    batch = next(batches)  # compiles the collector's policy
    steps = batch.shape[1]
    act = _act(agent.actor, env, compiled=bool(exp.cfg.trainer.compile_policy))
    floors.slot_loop(env, act, 2)  # compiles the floor's network
    with torch.no_grad():
        loss.value_estimator(batch)
    flat = batch.reshape(-1)
    critic = rule.critic.module
    adam = floors.adam_state(critic)
    obs, target = flat.get(K.OBSERVATION), flat.get("value_target").reshape(-1, 1)
    epochs = rule.epochs
    nxt = batch.get("next")
    random_action = env.full_action_spec.rand()
    random_action.update(env.reset().select(*env.observation_keys))
    fixed = (random_action.get(K.MOVE), random_action.get(K.SCHEDULE).reshape(-1, 1),
             random_action.get(K.OFFLOAD).reshape(-1, 1))  # fmt: skip
    greedy = _act(agent.actor, env, deterministic=True)
    payload = _checkpoint_payload(exp)
    fisher_rows = max(1, round(flat.numel() * loss.fisher_fraction))
    batch_pass, fisher_pass = _pass(agent.actor, flat), _pass(agent.actor, flat[:fisher_rows])
    evaluations: list[int] = []
    start_params = [p.detach().clone() for p in loss._actor_params()]

    def actor_step() -> None:
        evaluations.append(_line_search_evaluations(loss, flat.clone(False)))
        with torch.no_grad():  # the next round steps from the same parameters
            for p, p0 in zip(loss._actor_params(), start_params, strict=True):
                p.copy_(p0)

    _, old = loss._forward(flat)  # the actor step's forward, which the set-up reuses

    def fisher_setup() -> None:
        loss._fisher(flat, old)

    def gae_floor() -> None:
        floors.gae_loop(critic, batch.get(K.OBSERVATION), nxt.get(K.OBSERVATION),
                        nxt.get(K.REWARD), nxt.get(K.DONE), loss.value_estimator.gamma.item(),
                        loss.value_estimator.lmbda.item())  # fmt: skip

    def critic_floor() -> None:
        for _ in range(epochs):
            floors.critic_steps(critic, adam, obs, target, rule.minibatch_size)

    fns = {
        "collection": lambda: next(batches),
        "collection floor": lambda: floors.slot_loop(env, act, steps),
        "env.step": lambda: env.step(random_action.clone()),
        "env.step floor": lambda: floors.slot_loop(env, lambda o, m: fixed, 1),
        "gae": lambda: _no_grad(loss.value_estimator, batch),
        "gae floor": gae_floor,
        "actor": actor_step,
        "pass": batch_pass,
        "fisher set-up": fisher_setup,
        "fisher pass": fisher_pass,
        "critic": lambda: rule.regress_critic(flat),
        "critic floor": critic_floor,
        "evaluation": lambda: exp._evaluate(prefix="eval/"),
        "evaluation floor": lambda: floors.slot_loop(exp.eval_env, greedy, env.max_episode_steps),
        "checkpoint": exp._checkpoint,
        "checkpoint floor": lambda: torch.save(payload, exp.run_dir / "floor.pt"),
    }
    t = interleaved(fns, repeats)
    # TRPO's passes (a forward 1/3, a backward 2/3), per problem (two with kl_constraint=
    # separate): a gradient on the batch (1), the Fisher set-up (a forward and the J^T u graph:
    # 1 pass of the Fisher rows), cg_iters Gauss-Newton products (two backwards: 4/3 pass of
    # the rows each); then the line searches' candidates (a forward of the batch each)
    problems = 2 if loss.kl_constraint == "separate" else 1
    actor_floor = problems * (t["pass"] + t["fisher pass"] * (1 + 4 / 3 * loss.cg_iters))
    actor_floor += statistics.median(evaluations) * t["pass"] / 3
    return {
        "collection": ratio(t["collection"], t["collection floor"]),
        "env.step (random actions)": ratio(t["env.step"], t["env.step floor"]),
        "value estimation (GAE)": ratio(t["gae"], t["gae floor"]),
        "actor step (TRPO)": ratio(t["actor"], actor_floor,
                                   line_search_forwards=statistics.median(evaluations)),
        "Fisher set-up (one problem)": ratio(t["fisher set-up"], t["fisher pass"]),
        "critic regression": ratio(t["critic"], t["critic floor"]),
        "evaluation": ratio(t["evaluation"], t["evaluation floor"]),
        "checkpoint": ratio(t["checkpoint"], t["checkpoint floor"]),
        "_pass": {"batch_s": t["pass"], "fisher_rows_s": t["fisher pass"],
                  "rows": float(flat.numel()), "fisher_rows": float(fisher_rows)},
    }  # fmt: skip


def _line_search_evaluations(loss: TRPOLoss, td: TensorDictBase) -> int:
    """One TRPO actor step on ``td``; returns how many candidates its line searches tried."""
    tried, search = [0], trpo.backtracking_line_search

    def counted(*args, **kwargs):
        result = search(*args, **kwargs)
        tried[0] += result.backtracks + int(result.accepted)
        return result

    trpo.backtracking_line_search = counted
    try:
        loss.update_actor(td)
    finally:
        trpo.backtracking_line_search = search
    return tried[0]


def _pass(actor, rows: TensorDictBase) -> Callable[[], None]:
    """One forward+backward of the actor's network on ``rows`` (plain tensors)."""
    network = _network(actor)
    observation, n = rows.get(K.OBSERVATION), rows.numel()
    schedule = rows.get(K.SCHEDULE).reshape(-1, 1).long()
    offload = rows.get(K.OFFLOAD).reshape(-1, 1).long()
    move, advantage = torch.zeros(n, 2), torch.randn(n)
    return lambda: floors.forward_backward(network, observation, move, schedule, offload,
                                           advantage)  # fmt: skip


def _no_grad(fn: Callable, *args) -> None:
    with torch.no_grad():
        fn(*args)
