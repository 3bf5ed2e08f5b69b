"""The off-policy agents' training speed (issue 29): frames/s of our DQN beside Stable-Baselines3's
DQN on CartPole-v1 at the RL Zoo's settings (50k frames; 128 gradient steps of 64 rows every 256
frames), the runs alternated in one process and their medians taken; our update's parts beside a
plain-torch floor that does the same arithmetic; and the frames/s of the four off-policy agents
on the UAV task at their default settings.

Frames/s are of the training loop: collection and updates (the trainer's ``time/collect`` and
``time/update``; SB3's ``learn``), without the evaluations and checkpoints around them, by the
wall clock and by the process's CPU time (what a run alone would take on a loaded machine: every
run here uses one thread). SB3 is a benchmark-only dependency (``pip install -e '.[bench]'``).
"""

from __future__ import annotations

import copy
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate
from torch import nn
from torchrl.collectors import Collector

from uav_torchrl.agents.dqn import INDEX
from uav_torchrl.agents.offpolicy import clip_grad_norm
from uav_torchrl.cli import CONF_DIR
from uav_torchrl.components import make_agent
from uav_torchrl.envs import keys as K
from uav_torchrl.training.experiment import Experiment

CARTPOLE = "experiment=validate_dqn_cartpole"  # our DQN at the Zoo's settings
# ... as it ran before issue 29's last changes: TorchRL's SerialEnv of GymEnvs, the eager loss
BEFORE = ("env.vectorize=serial", "trainer.compile_update=false")
# rl-zoo3's hyperparams/dqn.yml for CartPole-v1 (what validate_dqn_cartpole.yaml mirrors)
ZOO = {"learning_rate": 2.3e-3, "batch_size": 64, "buffer_size": 100_000,
       "learning_starts": 1000, "gamma": 0.99, "target_update_interval": 10,
       "train_freq": 256, "gradient_steps": 128, "exploration_fraction": 0.16,
       "exploration_final_eps": 0.04, "policy_kwargs": {"net_arch": [256, 256]}}  # fmt: skip
UAV_AGENTS = ("dqn", "ddpg", "pdqn", "mpdqn")
PARTS = ("collect", "store", "sample", "forward", "backward", "optimizer", "target")


def _config(*overrides: str):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=list(overrides))


def _loop_seconds(rows: list[dict[str, Any]]) -> float:
    return sum(r.get("time/collect", 0.0) + r.get("time/update", 0.0) for r in rows)


def trained(*overrides: str) -> tuple[list[dict[str, Any]], list[float]]:
    """The metric rows of a training run of ``overrides`` (no logger, no evaluation or checkpoint
    before the end; in a temporary dir) and the CPU seconds of each batch (its collection and
    the agent's update)."""
    torch._dynamo.reset()  # each run compiles afresh, not against the earlier runs' recompile limit
    cfg = _config(*overrides, "logger=none", "trainer.eval_interval=1000000",
                  "trainer.checkpoint_interval=1000000", "trainer.progress=false",
                  "compare_baselines=false")  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        experiment = Experiment(cfg, Path(tmp) / "run", name="bench")
        cpu = _cpu_per_batch(experiment)
        experiment.run()
        return experiment.logger.rows, cpu


def _cpu_per_batch(experiment: Experiment) -> list[float]:
    """Wraps the experiment's batches and its agent's update so that each batch's CPU seconds
    (``time.process_time``, collection then update) are appended to the returned list."""
    cpu: list[float] = []
    pending = [0.0]
    batches, update = experiment._batches, experiment.agent.update

    def timed_batches():
        it = batches()
        while True:
            start = time.process_time()
            batch = next(it, None)
            if batch is None:
                return
            pending[0] = time.process_time() - start
            yield batch

    def timed_update(batch):
        start = time.process_time()
        out = update(batch)
        cpu.append(pending[0] + time.process_time() - start)
        return out

    experiment._batches, experiment.agent.update = timed_batches, timed_update
    return cpu


def ours_cartpole(frames: int, seed: int, *overrides: str) -> tuple[float, float]:
    """Frames/s of our DQN's training loop at the Zoo's settings: by the wall clock, by CPU."""
    rows, cpu = trained(CARTPOLE, f"trainer.total_frames={frames}", f"seed={seed}", *overrides)
    return rows[-1]["frames"] / _loop_seconds(rows), rows[-1]["frames"] / sum(cpu)


def ours_before(frames: int, seed: int) -> tuple[float, float]:
    """:func:`ours_cartpole` with :data:`BEFORE`'s settings."""
    return ours_cartpole(frames, seed, *BEFORE)


def sb3_cartpole(frames: int, seed: int) -> tuple[float, float]:
    """Frames/s of Stable-Baselines3's DQN ``learn`` at the Zoo's settings: wall, CPU."""
    try:
        from stable_baselines3 import DQN
    except ImportError as err:
        raise SystemExit(
            "the off-policy benchmark runs Stable-Baselines3 beside our DQN: "
            "pip install -e '.[bench]'"
        ) from err
    model = DQN("MlpPolicy", gym.make("CartPole-v1"), seed=seed, device="cpu", verbose=0, **ZOO)
    start, cpu = time.perf_counter(), time.process_time()
    model.learn(frames)
    return frames / (time.perf_counter() - start), frames / (time.process_time() - cpu)


def _median_ms(fn: Callable[[], object], calls: int, repeats: int) -> float:
    """Median over ``repeats`` of the mean milliseconds of ``calls`` calls of ``fn``."""
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            fn()
        times.append((time.perf_counter() - start) / calls * 1e3)
    return statistics.median(times)


def ours_parts(repeats: int, batches: int = 8) -> tuple[dict[str, float], Any]:
    """Our CartPole DQN's parts, in ms: ``collect`` and ``store`` a frame (the trainer's
    collector, ``agent.store``), and per update ``sample`` (one minibatch's share of
    ``agent.minibatches``), the loss's ``forward``, its ``backward``, the ``optimizer`` step
    (clipping included) and the ``target`` update. Returns the agent too (its buffer feeds the
    floor)."""
    cfg = _config(CARTPOLE)
    t = cfg.trainer
    torch.manual_seed(0)
    env = instantiate(cfg.env, batch_size=[t.num_envs], seed=0, device="cpu")
    agent = make_agent(cfg.agent, env=env, device="cpu")
    torch._dynamo.reset()
    if t.compile_update:
        agent.compile_update()
    collector = Collector(env, agent.policy, track_traj_ids=False,
                          frames_per_batch=t.frames_per_batch, total_frames=-1,
                          auto_register_policy_transforms=False)  # fmt: skip
    it = iter(collector)
    next(it)
    out = {"collect": _median_ms(lambda: next(it), batches, repeats) / t.frames_per_batch}
    batch = next(it)
    out["store"] = _median_ms(lambda: agent.store(batch), batches, repeats) / batch.numel()
    collector.shutdown()
    n = int(agent.utd_ratio * t.frames_per_batch)
    out["sample"] = _median_ms(lambda: list(agent.minibatches(n)), 4, repeats) / n
    sample = next(agent.minibatches(1))
    optimizers = list(agent.optimizers().values())

    def forward():
        return agent.loss_outputs(sample)["loss"]

    def backward():
        for opt in optimizers:
            opt.zero_grad(set_to_none=True)
        forward().backward()

    out["forward"] = _median_ms(forward, 100, repeats)
    out["backward"] = _median_ms(backward, 100, repeats) - out["forward"]
    out["optimizer"] = _median_ms(lambda: agent._step_optimizers(optimizers), 100, repeats)
    out["target"] = _median_ms(agent._target_step, 100, repeats)
    return out, agent


class _Floor:
    """The same arithmetic in plain torch: the Q-network as an ``nn.Sequential`` of the same
    sizes, the transitions as plain tensors, a DQN update written out (TD(0) target from the
    target network, Huber loss, the same fused Adam and clipping), and collection as a Python
    loop over gymnasium envs that calls the network on a tensor."""

    def __init__(self, agent: Any, cfg) -> None:
        data = agent.buffer[: len(agent.buffer)]
        self.obs, self.action = data[K.OBSERVATION], data[INDEX]
        self.next_obs = data["next", K.OBSERVATION]
        self.reward = data["next", K.REWARD].squeeze(-1)
        self.terminated = data["next", K.TERMINATED].squeeze(-1).float()
        cells, obs_dim = list(cfg.agent.q_cells), self.obs.shape[-1]
        layers, width = [], obs_dim
        for c in cells:
            layers += [nn.Linear(width, c), nn.ReLU()]
            width = c
        self.net = nn.Sequential(*layers, nn.Linear(width, 2))
        mlp = agent.q_network[0].module
        self.net.load_state_dict(mlp.state_dict())  # the agent's weights, and its target's
        self.target = copy.deepcopy(self.net).requires_grad_(False)
        with agent.loss.target_value_network_params.to_module(agent.loss.value_network):
            self.target.load_state_dict(mlp.state_dict())
        self.params = list(self.net.parameters())
        self.opt = torch.optim.Adam(self.params, lr=cfg.agent.lr, fused=True)
        self.gamma, self.batch, self.max_norm = cfg.agent.gamma, 64, cfg.agent.max_grad_norm
        self.envs = [gym.make("CartPole-v1") for _ in range(cfg.trainer.num_envs)]
        self.state = np.stack([e.reset(seed=i)[0] for i, e in enumerate(self.envs)])

    def sample(self, n: int) -> list[torch.Tensor]:
        return list(torch.randint(len(self.obs), (n * self.batch,)).split(self.batch))

    def forward(self, i: torch.Tensor) -> torch.Tensor:
        q = self.net(self.obs[i]).gather(-1, self.action[i].unsqueeze(-1)).squeeze(-1)
        with torch.no_grad():
            best = self.target(self.next_obs[i]).amax(-1)
            y = self.reward[i] + self.gamma * (1 - self.terminated[i]) * best
        return F.smooth_l1_loss(q, y)

    def backward(self, i: torch.Tensor) -> None:
        self.opt.zero_grad(set_to_none=True)
        self.forward(i).backward()

    def step(self) -> None:
        clip_grad_norm(self.params, self.max_norm)
        self.opt.step()

    def copy_target(self) -> None:
        torch._foreach_copy_(list(self.target.parameters()), self.params)

    def collect(self, frames: int) -> None:
        obs = torch.as_tensor(self.state)
        steps = frames // len(self.envs)
        store = torch.empty(steps, len(self.envs), obs.shape[-1])
        for t in range(steps):
            with torch.no_grad():
                action = self.net(obs).argmax(-1)
            explore = torch.rand(len(self.envs)) < 0.05
            action = torch.where(explore, torch.randint(2, action.shape), action).tolist()
            out = []
            for env, a in zip(self.envs, action, strict=True):
                o, _, term, trunc, _ = env.step(a)
                out.append(env.reset()[0] if term or trunc else o)
            store[t] = obs
            obs = torch.as_tensor(np.stack(out))


def floor_parts(agent: Any, repeats: int) -> dict[str, float]:
    """:class:`_Floor`'s parts, in ms (the same names as :func:`ours_parts`; its ``target`` is a
    copy every 129 updates, as our hard update's, per update)."""
    cfg = _config(CARTPOLE)
    floor = _Floor(agent, cfg)
    i = floor.sample(1)[0]
    out = {"collect": _median_ms(lambda: floor.collect(256), 8, repeats) / 256, "store": 0.0,
           "sample": _median_ms(lambda: floor.sample(128), 4, repeats) / 128}  # fmt: skip
    out["forward"] = _median_ms(lambda: floor.forward(i), 100, repeats)
    out["backward"] = _median_ms(lambda: floor.backward(i), 100, repeats) - out["forward"]
    out["optimizer"] = _median_ms(floor.step, 100, repeats)
    out["target"] = _median_ms(floor.copy_target, 100, repeats) / 129
    return out


def uav_rates(agent: str, frames: int, *overrides: str) -> dict[str, float]:
    """``agent``'s training loop on the UAV task at its defaults for ``frames`` frames: frames/s
    after the warm-up (the median over batches), the warm-up's seconds (collection only, the
    compiled policy's compilation included) and the 200k frames' loop time they make."""
    cfg = _config(f"agent={agent}")
    rows, cpu = trained(f"agent={agent}", f"trainer.total_frames={frames}", *overrides)
    warmup = cfg.agent.replay.warmup_frames
    after = [i for i, r in enumerate(rows) if r["frames"] > warmup]
    per_batch = cfg.trainer.frames_per_batch
    rate = statistics.median(per_batch / _loop_seconds([rows[i]]) for i in after)
    cpu_rate = statistics.median(per_batch / cpu[i] for i in after)
    warmup_s = _loop_seconds(rows[: after[0]])
    warmup_cpu = sum(cpu[: after[0]])
    left = cfg.trainer.total_frames - warmup
    return {"frames_per_s": rate, "cpu_frames_per_s": cpu_rate, "warmup_s": warmup_s,
            "default_s": warmup_s + left / rate, "default_cpu_s": warmup_cpu + left / cpu_rate,
            "default_frames": cfg.trainer.total_frames}  # fmt: skip


def load() -> str:
    """The machine's load averages now (``uptime``'s 1, 5 and 15 minutes)."""
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def run(frames: int = 50_176, repeats: int = 3, uav_frames: int = 20_000,
        agents: tuple[str, ...] = UAV_AGENTS, part_repeats: int = 5) -> dict:  # fmt: skip
    """Every measurement: ``cartpole`` (ours and SB3's frames/s, ``repeats`` runs of each
    alternated, with their medians), ``parts`` and ``floor`` (ms), ``uav`` (per agent)."""
    torch.set_num_threads(1)
    out: dict[str, Any] = {"load_start": load(), "frames": frames, "repeats": repeats}
    runs: dict[str, list[tuple[float, float]]] = {"ours": [], "before": [], "sb3": []}
    order = [("ours", ours_cartpole), ("before", ours_before), ("sb3", sb3_cartpole)]
    for r in range(repeats):  # alternated, each going first in turn
        for name, fn in order[r % 3 :] + order[: r % 3]:
            runs[name].append(fn(frames, r))
    out["cartpole"] = {}
    for name, values in runs.items():
        wall, cpu = [v[0] for v in values], [v[1] for v in values]
        out["cartpole"].update({name: wall, f"{name}_cpu": cpu,
                                f"{name}_median": statistics.median(wall),
                                f"{name}_cpu_median": statistics.median(cpu)})  # fmt: skip
    out["parts"], agent = ours_parts(part_repeats)
    out["floor"] = floor_parts(agent, part_repeats)
    out["uav"] = {a: uav_rates(a, uav_frames) for a in agents}
    torch.set_num_threads(2)  # the machine's cores: a run alone here
    out["uav"]["dqn, 2 torch threads"] = uav_rates("dqn", uav_frames)
    torch.set_num_threads(1)
    out["uav_frames"] = uav_frames
    out["load_end"] = load()
    return out


def _per_frame(parts: dict[str, float], utd: float = 0.5) -> float:
    """ms a collected frame: its collection and storing, and ``utd`` updates."""
    update = sum(parts[p] for p in PARTS[2:])
    return parts["collect"] + parts["store"] + utd * update


def markdown(results: dict, command: str, machine: str) -> str:
    """The benchmarks.md section of a :func:`run`."""
    r, c = results, results["cartpole"]
    ratio = c["ours_median"] / c["sb3_median"]
    cpu_ratio = c["ours_cpu_median"] / c["sb3_cpu_median"]
    runs = lambda xs: ", ".join(f"{x:,.0f}" for x in xs)  # noqa: E731
    lines = [
        f"Measured on {machine}; load averages {r['load_start']} at the start, "
        f"{r['load_end']} at the end (the machine is shared).", "",
        f"Command: `{command}`", "",
        f"DQN on CartPole-v1 at the RL Zoo's settings, {r['frames']:,} frames, "
        f"{r['repeats']} runs of each alternated in one process (one torch thread); frames/s of "
        "the training loop (collection and updates), by the wall clock and by CPU time:", "",
        "| | frames/s (median) | runs | frames/s of CPU time (median) | runs |",
        "|---|---:|---|---:|---|",
        f"| ours (`python -m uav_torchrl.train {CARTPOLE}`: a gymnasium vector env, the "
        f"compiled loss) | {c['ours_median']:,.0f} | "
        f"{runs(c['ours'])} | {c['ours_cpu_median']:,.0f} | {runs(c['ours_cpu'])} |",
        f"| ours before (`{' '.join(BEFORE)}`: TorchRL's `SerialEnv`, the eager loss) | "
        f"{c['before_median']:,.0f} | {runs(c['before'])} | {c['before_cpu_median']:,.0f} | "
        f"{runs(c['before_cpu'])} |",
        f"| Stable-Baselines3 `DQN` | {c['sb3_median']:,.0f} | {runs(c['sb3'])} | "
        f"{c['sb3_cpu_median']:,.0f} | {runs(c['sb3_cpu'])} |",
        "", f"Ours / SB3: **{ratio:.2f}x** by the wall clock ({'met' if ratio >= 1 else 'NOT met'}"
        f": at least 1x), {cpu_ratio:.2f}x by CPU time.",
        "", "Our update's parts beside the plain-torch floor (ms; `collect` and `store` per frame, "
        "the rest per gradient update of 64 rows):", "",
        "| part | ours | floor | ratio |", "|---|---:|---:|---:|",
    ]  # fmt: skip
    ours, floor = r["parts"], r["floor"]
    for p in PARTS:
        ratio_p = f"{ours[p] / floor[p]:.1f}x" if floor[p] > 0 else "-"
        lines.append(f"| {p} | {ours[p]:.3f} | {floor[p]:.3f} | {ratio_p} |")
    a, b = _per_frame(ours), _per_frame(floor)
    lines.append(f"| a frame (collect + store + 0.5 updates) | {a:.3f} | {b:.3f} | {a / b:.1f}x |")
    lines += ["", f"The off-policy agents on the UAV task at their defaults "
              f"(`python -m uav_torchrl.train agent=<name>`), {r['uav_frames']:,} frames each: "
              "frames/s after the warm-up (median over batches), and the default run's loop time "
              "that makes (warm-up measured, the rest at that rate); by the wall clock and by CPU "
              "time:", "",
              "| agent | frames/s | of CPU time | warm-up (s) | default frames | loop time | "
              "of CPU time |", "|---|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    for name, u in r["uav"].items():
        wall, cpu = u["default_s"] / 60, u["default_cpu_s"] / 60
        lines.append(f"| `{name}` | {u['frames_per_s']:,.0f} | {u['cpu_frames_per_s']:,.0f} | "
                     f"{u['warmup_s']:.0f} | {u['default_frames']:,} | {wall:.1f} min | "
                     f"{cpu:.1f} min |")  # fmt: skip
    return "\n".join(lines)
