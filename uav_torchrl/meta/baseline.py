"""Advantages of a phase's trajectories, per task: MAML's linear feature baseline (Duan et al.
2016; Finn et al. 2017) fitted per task on the task's own ``K`` trajectories in one batched
solve, or a shared critic's values, then GAE (TorchRL's functional estimator)."""

from __future__ import annotations

import torch
from torch import Tensor
from torchrl.objectives.value.functional import generalized_advantage_estimate

# Ridge term of the least-squares fit, relative to the mean diagonal of X^T X (MAML: 1e-5).
_RIDGE = 1e-5


def discounted_returns(reward: Tensor, gamma: float) -> Tensor:
    """Reward-to-go ``sum_{s >= t} gamma^(s-t) r_s`` of whole episodes ``[..., T]``."""
    out = torch.empty_like(reward)
    running = torch.zeros_like(reward[..., 0])
    for t in range(reward.shape[-1] - 1, -1, -1):
        running = reward[..., t] + gamma * running
        out[..., t] = running
    return out


def linear_features(observation: Tensor) -> Tensor:
    """``[obs, obs^2, t, t^2, t^3, 1]`` of ``[..., T, D]`` observations, ``t`` the slot index
    over 100 (MAML's features). Padded sensors' entries are 0 in the observation (SPEC 1.5),
    hence 0 here: the ridge term gives them zero weight."""
    steps = observation.shape[-2]
    t = torch.arange(steps, dtype=observation.dtype, device=observation.device) / 100.0
    t = t.expand(*observation.shape[:-1])[..., None]
    ones = torch.ones_like(t)
    return torch.cat([observation, observation**2, t, t**2, t**3, ones], -1)


def fit_linear_baseline(observation: Tensor, returns: Tensor) -> Tensor:
    """Per-task values of the linear feature baseline fitted to each task's own returns.

    Args:
        observation: ``[I, K, T, D]``, the K whole trajectories of each of I tasks.
        returns: ``[I, K, T]`` discounted returns.

    Returns:
        The fitted values ``[I, K, T]``: one ridge least-squares solve for all tasks
        (``torch.linalg.lstsq`` of the batched normal equations).
    """
    n_tasks = observation.shape[0]
    # float64: the normal equations square the features' condition number
    x = linear_features(observation.double()).reshape(n_tasks, -1, observation.shape[-1] * 2 + 4)
    y = returns.double().reshape(n_tasks, -1, 1)
    gram = x.transpose(-1, -2) @ x
    scale = gram.diagonal(dim1=-2, dim2=-1).mean(-1).clamp_min(1e-8)
    eye = torch.eye(gram.shape[-1], dtype=gram.dtype, device=gram.device)
    gram = gram + _RIDGE * scale[:, None, None] * eye
    weights = torch.linalg.lstsq(gram, x.transpose(-1, -2) @ y).solution
    return (x @ weights).reshape(returns.shape).to(returns.dtype)


def gae(reward: Tensor, value: Tensor, gamma: float, lmbda: float) -> tuple[Tensor, Tensor]:
    """GAE advantages and value targets ``[..., T]`` of whole episodes that end (terminate)
    at their last step; ``value`` is ``V(s_t)``, ``V`` after the end is 0."""
    next_value = torch.cat([value[..., 1:], torch.zeros_like(value[..., :1])], -1)
    done = torch.zeros_like(reward, dtype=torch.bool)
    done[..., -1] = True
    adv, target = generalized_advantage_estimate(
        gamma, lmbda, value[..., None], next_value[..., None], reward[..., None], done[..., None],
        done[..., None], time_dim=-2,
    )  # fmt: skip
    return adv[..., 0], target[..., 0]


def normalize_per_task(advantage: Tensor) -> Tensor:
    """Advantages ``[I, ...]`` standardised over each task's own samples."""
    flat = advantage.reshape(advantage.shape[0], -1)
    mean, std = flat.mean(-1), flat.std(-1)
    shape = (-1, *[1] * (advantage.ndim - 1))
    return (advantage - mean.view(shape)) / (std.view(shape) + 1e-8)
