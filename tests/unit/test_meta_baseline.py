"""The per-task advantages of MLCADRL: the linear feature baseline fitted per task in one
batched solve, discounted returns, GAE and per-task normalisation."""

import pytest
import torch

from uav_torchrl.meta.baseline import (
    discounted_returns,
    fit_linear_baseline,
    gae,
    linear_features,
    normalize_per_task,
)


def test_the_batched_fit_is_each_tasks_own_least_squares_and_exact_on_its_features():
    gen = torch.Generator().manual_seed(0)
    obs = torch.rand(4, 6, 20, 3, generator=gen)  # 4 tasks, 120 rows each, 10 features
    obs[..., 2] = 0.0  # a padded sensor's entry: zero in every row
    weights = torch.randn(4, 10, generator=gen)
    returns = (linear_features(obs) * weights[:, None, None]).sum(-1)
    values = fit_linear_baseline(obs, returns)
    torch.testing.assert_close(values, returns, rtol=0, atol=1e-2)  # the ridge shrinks a little
    for i in range(4):
        alone = fit_linear_baseline(obs[i : i + 1], returns[i : i + 1] + 0.1 * i)
        both = fit_linear_baseline(obs, returns + 0.1 * torch.arange(4.0)[:, None, None])
        torch.testing.assert_close(alone[0], both[i], rtol=1e-5, atol=1e-4)


def test_an_underdetermined_fit_is_finite_and_deterministic():
    gen = torch.Generator().manual_seed(1)
    obs = torch.rand(3, 2, 6, 36, generator=gen) * (torch.rand(36, generator=gen) > 0.3)
    returns = -1000 * torch.rand(3, 2, 6, generator=gen)
    a, b = fit_linear_baseline(obs, returns), fit_linear_baseline(obs, returns)
    assert torch.isfinite(a).all() and torch.equal(a, b)


def test_returns_gae_and_normalisation_by_hand():
    reward = torch.tensor([[1.0, 2.0, 3.0]])
    torch.testing.assert_close(discounted_returns(reward, 0.5), torch.tensor([[2.75, 3.5, 3.0]]))
    value = torch.tensor([[0.5, 1.0, 2.0]])
    adv, target = gae(reward, value, gamma=0.5, lmbda=0.8)
    deltas = [1 + 0.5 * 1.0 - 0.5, 2 + 0.5 * 2.0 - 1.0, 3 - 2.0]  # V after the end is 0
    expected = [0.0, 0.0, deltas[2]]
    expected[1] = deltas[1] + 0.4 * expected[2]
    expected[0] = deltas[0] + 0.4 * expected[1]
    torch.testing.assert_close(adv, torch.tensor([expected]))
    torch.testing.assert_close(target, adv + value)
    x = torch.randn(3, 4, 5) * torch.tensor([1.0, 10.0, 100.0])[:, None, None] + 7
    z = normalize_per_task(x)
    torch.testing.assert_close(z.reshape(3, -1).mean(-1), torch.zeros(3), atol=1e-5, rtol=0)
    assert z.reshape(3, -1).std(-1) == pytest.approx(torch.ones(3), rel=1e-4)
