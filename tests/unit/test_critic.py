"""The critic's regression: the written-out MLP gradient steps the parameters bit for bit as
autograd does (so results do not change), and other critics still train through autograd."""

from __future__ import annotations

import copy

import pytest
import torch
import torch.nn.functional as F
from torch import nn

from uav_torchrl.modules.networks import make_mlp
from uav_torchrl.objectives.critic import fit_critic, mlp_layers


def _autograd_fit(net, optimizer, x, y, epochs, size, coef):
    """The reference: the regression as it was written before the gradients were written out."""
    for _ in range(epochs):
        order = torch.randperm(x.shape[0])
        for xb, yb in zip(x[order].split(size), y[order].split(size), strict=True):
            loss = coef * F.mse_loss(net(xb), yb)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()


@pytest.mark.parametrize("activation", ["relu", "tanh", "elu"])
@pytest.mark.parametrize("fused", [True, False])
@pytest.mark.parametrize("threads", [1, 2])
def test_the_written_out_gradients_step_the_critic_exactly_as_autograd(activation, fused, threads):
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        torch.manual_seed(0)
        net = make_mlp(37, (64, 48), out_features=1, activation=activation)
        assert mlp_layers(net) is not None
        x, y = torch.randn(300, 37), torch.randn(300, 1)
        reference = copy.deepcopy(net)
        opt = torch.optim.Adam(net.parameters(), lr=1e-3, fused=fused)
        ref_opt = torch.optim.Adam(reference.parameters(), lr=1e-3, fused=fused)
        torch.manual_seed(1)
        fit_critic(net, opt, x, y, epochs=3, minibatch_size=64, coef=0.7)
        torch.manual_seed(1)
        _autograd_fit(reference, ref_opt, x, y, 3, 64, 0.7)
    finally:
        torch.set_num_threads(previous)
    for (name, a), b in zip(net.named_parameters(), reference.parameters(), strict=True):
        assert torch.equal(a, b), f"{name} differs by {(a - b).abs().max().item():.3g}"
    for p, q in zip(net.parameters(), reference.parameters(), strict=True):
        assert torch.equal(opt.state[p]["exp_avg_sq"], ref_opt.state[q]["exp_avg_sq"])


class _Residual(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.a, self.b = nn.Linear(8, 16), nn.Linear(16, 1)

    def forward(self, x):
        return self.b(torch.relu(self.a(x))) + x[..., :1]


@pytest.mark.parametrize(
    "make",
    [_Residual, lambda: nn.Sequential(nn.Linear(8, 4), nn.LayerNorm(4), nn.Linear(4, 1)),
     lambda: nn.Sequential(nn.Linear(8, 4), nn.ELU(alpha=0.5), nn.Linear(4, 1))],
    ids=["residual", "layernorm", "elu_alpha"],
)  # fmt: skip
def test_a_critic_the_written_out_gradients_do_not_cover_trains_through_autograd(make):
    torch.manual_seed(0)  # the network's initialisation too: not the collection order's RNG
    net = make()
    assert mlp_layers(net) is None
    x = torch.randn(256, 8)
    y = x[:, :1] * 2.0
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    first = fit_critic(net, opt, x, y, epochs=1, minibatch_size=64)["loss/critic"]
    last = fit_critic(net, opt, x, y, epochs=20, minibatch_size=64)["loss/critic"]
    assert last < 0.5 * first


def test_a_frozen_layer_keeps_its_weights():
    torch.manual_seed(0)
    net = make_mlp(8, (16,), out_features=1)
    net[0].weight.requires_grad_(False)
    before, trained = net[0].weight.clone(), net[2].weight.clone()
    opt = torch.optim.Adam([p for p in net.parameters() if p.requires_grad], lr=1e-2)
    fit_critic(net, opt, torch.randn(128, 8), torch.randn(128, 1), epochs=2, minibatch_size=64)
    assert torch.equal(net[0].weight, before)
    assert not torch.equal(net[2].weight, trained)
