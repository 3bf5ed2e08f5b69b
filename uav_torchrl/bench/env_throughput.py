"""Env throughput: the batched TorchRL env through ``env.step`` against the numpy single env."""

from __future__ import annotations

import time

import numpy as np
import torch

from uav_torchrl.bench.numpy_env import NumpyUAVEnv
from uav_torchrl.envs import UAVDataCollectionEnv, UAVEnvConfig, default_task


def torch_steps_per_second(
    batch: int, seconds: float, cfg: UAVEnvConfig, device: str = "cpu", seed: int = 0,
    kernel: str = "torch",
) -> float:  # fmt: skip
    """Env-steps per second (``batch`` envs each step) through ``env.step``, with a reset every
    ``T`` slots; the actions are 8 pre-drawn random batches used in turn."""
    env = UAVDataCollectionEnv(cfg, batch_size=[batch], seed=seed, device=device, kernel=kernel)
    torch.manual_seed(seed)
    actions = [env.full_action_spec.rand() for _ in range(8)]

    def episode() -> None:
        td = env.reset()
        for i in range(cfg.horizon):
            td.update(actions[i % 8])
            td = env.step(td).get("next")

    episode()  # warm-up
    return _rate(episode, seconds, batch * cfg.horizon, device)


def numpy_steps_per_second(seconds: float, cfg: UAVEnvConfig, seed: int = 0) -> float:
    """Env-steps per second of the plain numpy single environment (random actions)."""
    env = NumpyUAVEnv(cfg, default_task(cfg).positions[: cfg.n_sensors].numpy(), seed=seed)
    rng = np.random.default_rng(seed)
    moves = rng.uniform([0, -cfg.max_turn], [cfg.max_speed, cfg.max_turn], (cfg.horizon, 2))
    schedules = rng.integers(0, cfg.n_sensors + 1, cfg.horizon).tolist()
    offloads = rng.integers(0, 2, cfg.horizon).tolist()

    def episode() -> None:
        env.reset()
        for i in range(cfg.horizon):
            env.step(moves[i], schedules[i], offloads[i])

    episode()
    return _rate(episode, seconds, cfg.horizon, "cpu")


def _rate(episode, seconds: float, steps_per_episode: int, device: str) -> float:
    done, start = 0, time.perf_counter()
    while True:
        episode()
        done += steps_per_episode
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return done / elapsed


def run(
    batch_sizes: list[int], seconds: float, device: str = "cpu",
    kernels: tuple[str, ...] = ("torch", "cpp"),
) -> dict:  # fmt: skip
    """Measures every kernel at every batch size and the numpy baseline; returns
    ``{"rates": {kernel: {B: steps/s}}, "numpy": steps/s, "device", "threads"}``."""
    cfg = UAVEnvConfig()
    rates = {
        kernel: {b: torch_steps_per_second(b, seconds, cfg, device, kernel=kernel)
                 for b in batch_sizes}
        for kernel in kernels
    }  # fmt: skip
    baseline = numpy_steps_per_second(seconds, cfg)
    return {"rates": rates, "numpy": baseline, "device": device,
            "threads": torch.get_num_threads()}  # fmt: skip
