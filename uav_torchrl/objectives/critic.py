"""The critic's regression (SPEC 4: Adam on GAE targets in minibatches of 64), shared by CADRL's
TRPO update, MLCADRL's critic baseline and the warm starts."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from uav_torchrl.objectives.functional import explained_variance


def fit_critic(net: nn.Module, optimizer: torch.optim.Optimizer, inputs: torch.Tensor,
               target: torch.Tensor, epochs: int, minibatch_size: int,
               coef: float = 1.0) -> dict[str, float]:  # fmt: skip
    """Regresses ``net(inputs) [N, 1]`` on ``target [N, 1]``: ``epochs`` passes of Adam over
    minibatches (paper: J = 64), one shuffle an epoch with the minibatches as its slices.
    Returns ``loss/critic`` (the mean minibatch loss) and ``loss/explained_variance``.

    The steps index plain tensors and call the network directly: the tensordict round trip
    cost as much as the step's arithmetic at 64 rows."""
    losses = []
    for _ in range(epochs):
        order = torch.randperm(inputs.shape[0], device=inputs.device)
        shuffled = zip(inputs[order].split(minibatch_size), target[order].split(minibatch_size),
                       strict=True)  # fmt: skip
        for x, y in shuffled:
            loss = coef * F.mse_loss(net(x), y)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            losses.append(loss.detach())
    with torch.no_grad():
        values = net(inputs)
    return {
        "loss/critic": torch.stack(losses).mean().item(),
        "loss/explained_variance": float(explained_variance(values, target)),
    }
