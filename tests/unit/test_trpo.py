"""TRPO: conjugate gradient, the exact Fisher-vector product, the trust-region step, the line search
and the loss module on a rollout."""

import copy
import math

import pytest
import torch
import torch.distributions as D
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite

from tests.conftest import make_env
from uav_torchrl.modules import JointCategorical, make_actor, make_critic
from uav_torchrl.objectives import (
    GaussNewtonFisher,
    HessianFisher,
    TRPOLoss,
    backtracking_line_search,
    conjugate_gradient,
    explained_variance,
    fisher_vector_product,
    flat_grad,
    get_flat_params,
    head_kls,
    set_flat_params,
)

OBS = 3
SPEC = Composite(
    action=Composite(
        move=Bounded(torch.tensor([0.0, -1.0]), torch.tensor([2.0, 1.0]), shape=(2,)),
        schedule=Categorical(3),
        offload=Categorical(2),
    )
)


def tiny_actor(discrete_head: str = "factorized", seed: int = 0):
    """A 4-unit actor with non-trivial random weights (its Fisher is explicit at this size)."""
    torch.manual_seed(seed)
    actor = make_actor(SPEC, OBS, trunk_cells=(4,), discrete_head=discrete_head)
    with torch.no_grad():
        for p in actor.parameters():
            p.normal_(0.0, 0.5)
    return actor


def batch(actor, n: int = 64, seed: int = 0) -> TensorDict:
    """States, a schedule mask (SN 2 of some states absent), sampled actions, advantages that
    favour scheduling SN 1 and flying fast."""
    gen = torch.Generator().manual_seed(seed)
    mask = torch.ones(n, 3, dtype=torch.bool)
    mask[: n // 2, 2] = False
    td = TensorDict(
        {"observation": torch.randn(n, OBS, generator=gen), "schedule_mask": mask}, batch_size=[n]
    )
    with torch.no_grad():
        td = actor(td)
    advantage = (td["action", "schedule"] == 1).float() + td["action", "move"][:, :1].squeeze(-1)
    td["advantage"] = (advantage - advantage.mean()).unsqueeze(-1)
    return td


def params_of(actor) -> list[torch.Tensor]:
    return [p for p in actor.parameters() if p.requires_grad]


def mean_kl(old, actor, td) -> torch.Tensor:
    new = actor.get_dist(td.select("observation", "schedule_mask"))
    return sum(head_kls(old, new).values()).mean()


def kl_hessian(actor, td, head: str | None = None) -> torch.Tensor:
    """The explicit Fisher: Hessian of the mean KL(old || theta) at theta = theta_old, of the
    whole policy or of one head."""
    named = [(n, p) for n, p in actor.named_parameters() if p.requires_grad]
    sizes = [p.numel() for _, p in named]
    inputs = td.select("observation", "schedule_mask")
    with torch.no_grad():
        old = actor.get_dist(inputs)

    def kl_at(theta: torch.Tensor) -> torch.Tensor:
        values = TensorDict.from_module(actor).clone()
        for (name, p), chunk in zip(named, theta.split(sizes), strict=True):
            values.set(tuple(name.split(".")), chunk.view_as(p))
        with values.to_module(actor):
            kls = head_kls(old, actor.get_dist(inputs))
            return (sum(kls.values()) if head is None else kls[head]).mean()

    return torch.autograd.functional.hessian(kl_at, get_flat_params(params_of(actor)))


def trpo(actor, **kwargs) -> TRPOLoss:
    return TRPOLoss(actor, make_critic(OBS, cells=(4,)), **kwargs)


# -- pure functions ---------------------------------------------------------------------------
def test_conjugate_gradient_matches_a_direct_solve():
    gen = torch.Generator().manual_seed(0)
    m = torch.randn(20, 20, generator=gen, dtype=torch.float64)
    a = m @ m.T + 0.5 * torch.eye(20, dtype=torch.float64)
    b = torch.randn(20, generator=gen, dtype=torch.float64)
    x, quadratic = conjugate_gradient(lambda v: a @ v, b, iters=60, residual_tol=1e-20)
    torch.testing.assert_close(x, torch.linalg.solve(a, b))
    torch.testing.assert_close(quadratic, x @ a @ x)
    short = conjugate_gradient(lambda v: a @ v, b, iters=3)  # x^T A x also before convergence
    torch.testing.assert_close(short.quadratic, short.x @ a @ short.x)
    assert conjugate_gradient(lambda v: a @ v, torch.zeros(20, dtype=torch.float64)).x.eq(0).all()


@pytest.mark.parametrize("discrete_head", ["factorized", "joint"])
def test_fisher_vector_product_is_the_explicit_fisher(discrete_head):
    actor = tiny_actor(discrete_head)
    td = batch(actor)
    fisher = kl_hessian(actor, td)
    torch.testing.assert_close(fisher, fisher.T, atol=1e-5, rtol=0)
    assert torch.linalg.eigvalsh(fisher).min() > -1e-5  # positive semi-definite
    with torch.no_grad():
        old = actor.get_dist(td.select("observation", "schedule_mask"))
    fvp = fisher_vector_product(lambda: mean_kl(old, actor, td), params_of(actor), damping=0.1)
    for seed in range(3):
        v = torch.randn(fisher.shape[0], generator=torch.Generator().manual_seed(seed))
        torch.testing.assert_close(fvp(v), fisher @ v + 0.1 * v, atol=1e-5, rtol=1e-4)


def head_kl_hessians(actor, td) -> dict[str, torch.Tensor]:
    """The explicit Hessian of each head's mean KL at theta = theta_old."""
    with torch.no_grad():
        old = actor.get_dist(td.select("observation", "schedule_mask"))
    return {head: kl_hessian(actor, td, head) for head in head_kls(old, old)}


@pytest.mark.parametrize("discrete_head", ["factorized", "joint"])
def test_gauss_newton_fvp_is_the_explicit_fisher_and_splits_by_head(discrete_head):
    actor = tiny_actor(discrete_head)
    td = batch(actor)
    hessians = head_kl_hessians(actor, td)
    fisher = sum(hessians.values())
    torch.testing.assert_close(fisher, kl_hessian(actor, td), atol=1e-5, rtol=1e-4)
    loss = trpo(actor, fvp="gauss_newton", damping=0.1)
    assert loss.fvp == "gauss_newton"
    fvp = loss._fisher(td, None)
    assert isinstance(fvp, GaussNewtonFisher)
    exact = trpo(actor, fvp="double_backprop", damping=0.1)._fisher(td, None)
    assert isinstance(exact, HessianFisher)
    for seed in range(3):
        v = torch.randn(fisher.shape[0], generator=torch.Generator().manual_seed(seed))
        torch.testing.assert_close(fvp(v), fisher @ v + 0.1 * v, atol=1e-5, rtol=1e-4)
        for method in (fvp, exact):
            quadratics = method.quadratics(v)
            assert set(quadratics) == set(hessians)
            for head, h in hessians.items():
                expected = v @ h @ v + 0.1 * v @ v
                torch.testing.assert_close(quadratics[head], expected, atol=1e-5, rtol=1e-4)


@pytest.mark.parametrize("kl_constraint", ["joint", "per_head", "separate"])
def test_both_fisher_products_give_the_same_update(kl_constraint):
    reports, steps = {}, {}
    for method in ("gauss_newton", "double_backprop"):
        actor = tiny_actor()
        td = batch(actor)
        before = get_flat_params(params_of(actor))
        reports[method] = trpo(actor, kl_constraint=kl_constraint, fvp=method).update_actor(td)
        steps[method] = get_flat_params(params_of(actor)) - before
    assert reports["gauss_newton"]["accepted"].item() == 1
    torch.testing.assert_close(steps["gauss_newton"], steps["double_backprop"],
                               atol=1e-5, rtol=1e-3)  # fmt: skip
    for key in ("kl", "surrogate_after", "backtracks"):
        torch.testing.assert_close(reports["gauss_newton"][key], reports["double_backprop"][key],
                                   atol=1e-6, rtol=1e-3)  # fmt: skip


def test_backtracking_line_search_shrinks_until_improvement():
    def evaluate(x):  # f = -(x - 1)^2, always feasible
        return -((x.item() - 1.0) ** 2), True

    x0, step = torch.tensor([0.0]), torch.tensor([4.0])  # gradient 2 at 0: expected 8
    result = backtracking_line_search(evaluate, x0, step, 8.0, f0=-1.0, coeff=0.8)
    fractions = [0.8**k for k in range(10)]
    first = next(k for k, c in enumerate(fractions) if (1 - (4 * c - 1) ** 2) / (8 * c) > 0.1)
    assert result.accepted and result.backtracks == first
    torch.testing.assert_close(result.params, x0 + fractions[first] * step)
    infeasible = backtracking_line_search(lambda x: (1.0, False), x0, step, 8.0, f0=-1.0)
    assert not infeasible.accepted and infeasible.params is x0 and infeasible.backtracks == 10


def test_flat_parameter_helpers_round_trip():
    layer = torch.nn.Linear(3, 2)
    params = list(layer.parameters())
    flat = get_flat_params(params)
    set_flat_params(params, flat + 1.0)
    assert params[0] is layer.weight
    torch.testing.assert_close(get_flat_params(params), flat + 1.0)
    unused = torch.nn.Parameter(torch.ones(4))
    grad = flat_grad(layer.weight.sum(), [layer.weight, unused])
    assert torch.equal(grad, torch.cat([torch.ones(6), torch.zeros(4)]))


def test_explained_variance():
    target = torch.tensor([1.0, 2.0, 3.0, 4.0])
    assert explained_variance(target, target).item() == 1.0
    assert explained_variance(target.mean().expand(4), target).item() == pytest.approx(0.0)
    assert math.isnan(explained_variance(target, torch.ones(4)).item())


# -- the trust-region step --------------------------------------------------------------------
def test_full_step_lies_on_the_trust_region_boundary():
    actor = tiny_actor()
    td = batch(actor)
    fisher = kl_hessian(actor, td)
    loss = trpo(actor, max_kl=1e-4, damping=0.01, accept_ratio=0.0)
    before = get_flat_params(params_of(actor))
    report = loss.update_actor(td)
    assert report["accepted"].item() == 1 and report["backtracks"].item() == 0
    step = get_flat_params(params_of(actor)) - before
    quadratic = 0.5 * step @ (fisher @ step + 0.01 * step)
    assert quadratic.item() == pytest.approx(1e-4, rel=1e-3)
    assert report["kl"].item() <= 1e-4


@pytest.mark.parametrize("fisher_fraction", [1.0, 0.3])
@pytest.mark.parametrize("kl_constraint", ["joint", "per_head"])
@pytest.mark.parametrize("discrete_head", ["factorized", "joint"])
def test_update_improves_the_surrogate_within_the_trust_region(
    discrete_head, kl_constraint, fisher_fraction
):
    actor = tiny_actor(discrete_head)
    td = batch(actor)
    old_actor = copy.deepcopy(actor)
    loss = trpo(actor, max_kl=0.01, kl_constraint=kl_constraint, fisher_fraction=fisher_fraction)
    report = loss.update_actor(td)
    assert report["accepted"].item() == 1
    assert report["surrogate_after"] > report["surrogate_before"]
    with torch.no_grad():  # recomputed independently of the loss
        inputs = td.select("observation", "schedule_mask")
        old, new = old_actor.get_dist(inputs), actor.get_dist(inputs)
        kls = {k: v.mean() for k, v in head_kls(old, new).items()}
        log_ratio = sum(new.log_prob(td).values(True, True)) - sum(
            old.log_prob(td).values(True, True)
        )
    constrained = sum(kls.values()) if kl_constraint == "joint" else max(kls.values())
    assert constrained <= 1.5 * 0.01
    assert (log_ratio.exp() * td["advantage"].squeeze(-1)).mean() > td["advantage"].mean()
    torch.testing.assert_close(report["kl"], sum(kls.values()), atol=1e-6, rtol=1e-4)


def test_per_head_constraint_bounds_every_head_and_takes_a_larger_step():
    actor = tiny_actor()
    td = batch(actor)
    reports = {}
    for mode in ("joint", "per_head"):
        candidate = copy.deepcopy(actor)
        reports[mode] = trpo(candidate, max_kl=1e-3, kl_constraint=mode, accept_ratio=0.0)
        reports[mode] = reports[mode].update_actor(td)
    per_head = reports["per_head"]
    head_values = [per_head[f"kl_{h}"].item() for h in ("move", "schedule", "offload")]
    assert max(head_values) <= 1e-3 and max(head_values) > 0.5e-3
    assert per_head["kl"].item() == pytest.approx(sum(head_values), rel=1e-5)
    assert reports["joint"]["kl"].item() <= 1e-3
    assert per_head["step_norm"] > reports["joint"]["step_norm"]


def test_joint_kl_is_the_sum_of_independent_head_kls():
    torch.manual_seed(0)
    logits = [torch.randn(8, 3), torch.randn(8, 2), torch.randn(8, 3), torch.randn(8, 2)]
    a_p, b_p, a_q, b_q = logits
    p = JointCategorical((a_p[:, :, None] + b_p[:, None, :]).flatten(-2), sizes=(3, 2))
    q = JointCategorical((a_q[:, :, None] + b_q[:, None, :]).flatten(-2), sizes=(3, 2))
    heads = [D.Categorical(logits=x) for x in logits]
    per_head = D.kl_divergence(heads[0], heads[2]) + D.kl_divergence(heads[1], heads[3])
    torch.testing.assert_close(D.kl_divergence(p, q), per_head)


def test_failed_line_search_restores_the_parameters_exactly():
    actor = tiny_actor()
    td = batch(actor)
    before = [p.detach().clone() for p in params_of(actor)]
    loss = trpo(actor, accept_ratio=math.inf, backtrack_iters=4)  # nothing is good enough
    report = loss.update_actor(td)
    assert report["accepted"].item() == 0 and report["backtracks"].item() == 4
    assert report["step_norm"].item() == 0 and report["kl"].item() == 0
    assert all(torch.equal(p, q) for p, q in zip(params_of(actor), before, strict=True))


def test_zero_advantages_change_nothing():
    actor = tiny_actor()
    td = batch(actor)
    td["advantage"] = torch.zeros_like(td["advantage"])
    before = [p.detach().clone() for p in params_of(actor)]
    report = trpo(actor).update_actor(td)
    assert report["accepted"].item() == 0
    assert all(v.isfinite() for v in report.values())
    assert all(torch.equal(p, q) for p, q in zip(params_of(actor), before, strict=True))


# -- the loss module on a rollout -------------------------------------------------------------
def test_loss_on_a_rollout_with_gae_and_a_critic_loop():
    torch.manual_seed(0)
    env = make_env(4, n_sensors=3, max_sensors=5)
    obs = env.config.observation_dim
    actor = make_actor(env.full_action_spec, obs, trunk_cells=(16,))
    loss = TRPOLoss(actor, make_critic(obs, cells=(16,)))
    assert loss.value_estimator.gamma.item() == pytest.approx(0.99)
    assert loss.value_estimator.lmbda.item() == pytest.approx(0.95)
    with torch.no_grad():
        td = env.rollout(10, actor, break_when_any_done=False)
    out = loss(td)  # the estimator writes advantage and value_target
    assert td["advantage"].shape == td["value_target"].shape == (4, 10, 1)
    assert out["loss_objective"].requires_grad and out["loss_critic"].requires_grad
    assert {"kl", "entropy", "entropy_move", "explained_variance"} <= set(out.keys())
    assert all(v.isfinite() for v in out.values())
    optim = torch.optim.Adam(loss.critic_network_params.values(True, True), lr=1e-2)
    flat = td.reshape(-1)
    first = loss.critic_loss(flat).item()
    for _ in range(10):
        for idx in torch.randperm(flat.numel()).split(8):
            optim.zero_grad()
            loss.critic_loss(flat[idx]).backward()
            optim.step()
    assert loss.critic_loss(flat).item() < first
    report = loss.update_actor(td)
    assert all(v.isfinite() for v in report.values())


def test_fisher_fraction_is_validated():
    import pytest as _pytest
    from torchrl.data import Categorical

    from uav_torchrl.modules import make_actor, make_critic
    from uav_torchrl.objectives import TRPOLoss

    actor = make_actor(Categorical(3), 4, trunk_cells=(8,), mask_key=None)
    with _pytest.raises(ValueError, match=r"fisher_fraction=0.0 out of range"):
        TRPOLoss(actor, make_critic(4, cells=(8,)), fisher_fraction=0.0)
    with _pytest.raises(
        ValueError,
        match=r"fvp='exact' is unknown: allowed one of \['gauss_newton', 'double_backprop'\]",
    ):
        TRPOLoss(actor, make_critic(4, cells=(8,)), fvp="exact")


@pytest.mark.parametrize("discrete_head", ["factorized", "joint"])
def test_separate_heads_each_take_their_own_trust_region_step(discrete_head):
    actor = tiny_actor(discrete_head)
    td = batch(actor)
    reports = {}
    for mode in ("per_head", "separate"):
        candidate = copy.deepcopy(actor)
        loss = trpo(candidate, max_kl=1e-3, kl_constraint=mode, accept_ratio=0.0)
        reports[mode] = loss.update_actor(td)
    sep, shared = reports["separate"], reports["per_head"]
    heads = [k.removeprefix("kl_") for k in list(sep.keys()) if k.startswith("kl_")]
    assert sep["accepted"].item() == 1
    assert sep["surrogate_after"] > sep["surrogate_before"]
    # every head moves up to its own budget (the trunk is shared, so allow the others' share)
    assert all(sep[f"kl_{h}"].item() <= len(heads) * 1e-3 for h in heads)
    assert min(sep[f"kl_{h}"].item() for h in heads) > min(shared[f"kl_{h}"].item() for h in heads)


@pytest.mark.parametrize("discrete_head", ["factorized", "joint"])
def test_separate_problems_keep_the_whole_policy_in_its_region(discrete_head):
    # each actor's problem bounds the KL of every head (the trunk is shared), so a later problem
    # cannot move an earlier actor's head far outside its region
    actor = tiny_actor(discrete_head)
    loss = trpo(actor, max_kl=1e-3, kl_constraint="separate", accept_ratio=0.0)
    report = loss.update_actor(batch(actor))
    assert report["accepted"].item() == 1
    # two problems of at most max_kl each (<= 4 max_kl in general, 2 max_kl when the steps do
    # not interact: this batch gives 1.5e-3 and 1.6e-3); with only each group's own KL bounded,
    # its update reached 2.1e-3 (factorized) and 2.6e-3 (joint)
    assert report["kl"].item() <= 2 * 1e-3
