"""The critic's regression (SPEC 4: Adam on GAE targets in minibatches of 64), shared by CADRL's
TRPO update, MLCADRL's critic baseline and the warm starts.

At 64 rows a step's arithmetic is small and autograd's engine costs as much as the matmuls, so
an MLP critic (``nn.Sequential`` of ``nn.Linear`` and ReLU / Tanh / ELU, what
:func:`~uav_torchrl.modules.make_critic` builds) has its gradient written out
(:func:`mlp_gradients`): the same aten kernels in the same order as autograd's backward, so the
parameters after every step are bit for bit those of ``loss.backward()`` (a unit test checks it).
Any other critic module goes through autograd.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torchrl.modules import MLP

from uav_torchrl.objectives.functional import explained_variance

# activation module -> (forward, backward(grad, input, output)): autograd's own derivative ops
_ACTIVATIONS: dict[type[nn.Module], tuple[Callable, Callable]] = {
    nn.ReLU: (torch.relu, lambda g, x, y: torch.ops.aten.threshold_backward(g, y, 0)),
    nn.Tanh: (torch.tanh, lambda g, x, y: torch.ops.aten.tanh_backward(g, y)),
    nn.ELU: (F.elu, lambda g, x, y: torch.ops.aten.elu_backward(g, 1.0, 1, 1, False, x)),
}
_MEAN = 1  # torch's Reduction::Mean


def mlp_layers(net: nn.Module) -> list[nn.Module] | None:
    """``net``'s layers when it is an ``nn.Sequential`` of ``nn.Linear`` layers and plain
    activations that :func:`mlp_gradients` writes out (an ELU only with its default ``alpha``),
    ending with a linear layer; None otherwise (the regression then uses autograd)."""
    if not isinstance(net, nn.Sequential) or type(net).forward not in (
        nn.Sequential.forward, MLP.forward,
    ):  # fmt: skip
        return None
    if isinstance(net, MLP) and not isinstance(net.out_features, int):
        return None  # MLP reshapes a tuple out_features
    layers = list(net)
    for layer in layers:
        if isinstance(layer, nn.ELU) and (layer.alpha != 1.0 or layer.inplace):
            return None
        if not isinstance(layer, nn.Linear) and type(layer) not in _ACTIVATIONS:
            return None
    if not layers or not isinstance(layers[-1], nn.Linear):
        return None
    return layers


def mlp_gradients(layers: list[nn.Module], x: Tensor, y: Tensor,
                  coef: float) -> tuple[Tensor, list[Tensor]]:  # fmt: skip
    """``coef * mse(net(x), y)`` (no graph) and its gradient in every parameter of ``layers``
    (``weight, bias`` per linear layer, in ``net.parameters()`` order), by the backward
    formulas of autograd: ``grad_W = g^T h``, ``grad_b = sum g``, ``g <- act'(g W)``."""
    inputs, outputs, h = [], [], x
    for layer in layers:
        inputs.append(h)
        if isinstance(layer, nn.Linear):
            h = F.linear(h, layer.weight, layer.bias)
        else:
            h = _ACTIVATIONS[type(layer)][0](h)
        outputs.append(h)
    loss = coef * F.mse_loss(h, y)
    g = torch.ops.aten.mse_loss_backward(h.new_tensor(coef), h, y, _MEAN)
    grads: list[Tensor] = []
    for i in range(len(layers) - 1, -1, -1):
        layer = layers[i]
        if isinstance(layer, nn.Linear):
            if layer.bias is not None:
                grads.append(g.sum(0))
            grads.append(g.t().mm(inputs[i]))
            if i:
                g = g.mm(layer.weight)
        else:
            g = _ACTIVATIONS[type(layer)][1](g, inputs[i], outputs[i])
    return loss, grads[::-1]


def fit_critic(net: nn.Module, optimizer: torch.optim.Optimizer, inputs: torch.Tensor,
               target: torch.Tensor, epochs: int, minibatch_size: int,
               coef: float = 1.0) -> dict[str, float]:  # fmt: skip
    """Regresses ``net(inputs) [N, 1]`` on ``target [N, 1]``: ``epochs`` passes of Adam over
    minibatches (paper: J = 64), one shuffle an epoch with the minibatches as its slices.
    Returns ``loss/critic`` (the mean minibatch loss) and ``loss/explained_variance``.

    The steps index plain tensors and call the network directly (the tensordict round trip cost
    as much as the step's arithmetic at 64 rows); an MLP's gradients are written out
    (:func:`mlp_gradients`), the optimizer's own ``step`` applies them."""
    layers = mlp_layers(net)
    params = [p for p in net.parameters() if p.requires_grad]
    if layers is not None and len(params) != len(list(net.parameters())):
        layers = None  # a frozen layer: autograd knows which gradients to skip
    losses = []
    for _ in range(epochs):
        order = torch.randperm(inputs.shape[0], device=inputs.device)
        shuffled = zip(inputs[order].split(minibatch_size), target[order].split(minibatch_size),
                       strict=True)  # fmt: skip
        for x, y in shuffled:
            if layers is None:
                loss = coef * F.mse_loss(net(x), y)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
            else:
                with torch.no_grad():
                    loss, grads = mlp_gradients(layers, x, y, coef)
                for p, g in zip(params, grads, strict=True):
                    p.grad = g
            optimizer.step()
            losses.append(loss.detach())
    with torch.no_grad():
        values = net(inputs)
    return {
        "loss/critic": torch.stack(losses).mean().item(),
        "loss/explained_variance": float(explained_variance(values, target)),
    }
