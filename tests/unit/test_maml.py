"""MAML around CADRL's actor: per-task parameters, the vectorised and looped paths, the inner
step, the exact second-order meta-gradient and meta-Fisher, the outer TRPO step."""

import pytest
import torch

from uav_torchrl.agents.cadrl import CADRL
from uav_torchrl.envs import TaskSampler, UAVDataCollectionEnv, UAVEnvConfig
from uav_torchrl.meta import MAML, Adaptation, MetaTRPO, TaskPolicy
from uav_torchrl.meta.adaptation import per_env, phase_batch
from uav_torchrl.meta.maml import flat, leaves, unflat
from uav_torchrl.objectives import TRPOLoss
from uav_torchrl.objectives.functional import get_flat_params, set_flat_params
from uav_torchrl.objectives.heads import head_kls

N_TASKS, K, T = 3, 2, 6
HEADS = [
    {"schedule_head": "per_sensor", "scorer_cells": [8]},
    {"schedule_head": "linear", "discrete_head": "joint"},
    {"schedule_head": "linear", "continuous": "normal"},
]


def setup(actor_options=None, seed=0):
    """A tiny problem: 3 tasks of 2-4 sensors, 2 trajectories each of 6 slots."""
    torch.manual_seed(seed)
    cfg = UAVEnvConfig(n_sensors=2, max_sensors=4, horizon=T)
    env = UAVDataCollectionEnv(cfg, batch_size=[N_TASKS * K], seed=seed)
    env.set_tasks(per_env(TaskSampler(cfg, 2, 4, seed=seed).sample(N_TASKS), K))
    options = {"trunk_cells": [16], **(actor_options or HEADS[0])}
    actor = CADRL(env, TRPOLoss, actor=options).actor
    return env, actor


def collect(env, maml, params):
    with torch.no_grad():
        rollout = env.rollout(T, TaskPolicy(maml.task_actor, params), break_when_any_done=False)
    batch, _, _ = phase_batch(rollout, N_TASKS, maml, gamma=0.99, lmbda=0.95)
    return batch


def as_double(batch):
    batch.data = batch.data.apply(lambda x: x.double() if x.is_floating_point() else x)
    batch.advantage = batch.advantage.double()
    return batch


def adapted_phases(env, maml, double=False):
    """The inner batches (one per ``maml.inner_steps``, each collected with the parameters it
    adapts), the adaptation (with graphs unless first order), the post batch. With ``double``
    the batches are collected in float32, then the actor and the batches become float64 and
    the adaptation is taken again in float64 (for finite differences)."""
    keep, params, adaptation, batches = not maml.first_order, maml.expand(N_TASKS), Adaptation(), []
    for _ in range(maml.inner_steps):
        batches.append(collect(env, maml, params))
        params = maml.inner_step(params, batches[-1], adaptation, keep_graph=keep)
    post = collect(env, maml, params)
    if double:
        maml.actor.double()
        batches, post = [as_double(b) for b in batches], as_double(post)
        adaptation = maml.adapt(maml.expand(N_TASKS), batches, keep_graph=keep)
    return batches, adaptation, post


def phases(env, maml, double=False):
    """:func:`adapted_phases` of one inner step: its batch, the adaptation, the post batch."""
    batches, adaptation, post = adapted_phases(env, maml, double)
    return batches[0], adaptation, post


@pytest.mark.parametrize("options", HEADS)
def test_vectorised_and_looped_task_parameters_give_the_same_policy(options):
    env, actor = setup(options)
    maml = MAML(actor)
    params = maml.expand(N_TASKS).apply(lambda p: p + 0.05 * torch.randn_like(p))
    td = env.reset().reshape(N_TASKS, K)
    vmapped = maml.task_actor.dist_params(params, td)
    maml.task_actor.vectorize = False
    looped = maml.task_actor.dist_params(params, td)
    for key in vmapped["params"].keys(True, True):
        torch.testing.assert_close(vmapped["params", key], looped["params", key])
    # the meta-parameters expanded: every task acts as the actor itself
    theta = maml.expand(N_TASKS)
    reference = actor.get_dist_params(td.reshape(-1)).reshape(N_TASKS, K)
    own = maml.task_actor.dist_params(theta, td)
    for key in own["params"].keys(True, True):
        torch.testing.assert_close(own["params", key], reference["params", key])


def test_task_policy_acts_with_each_tasks_parameters_in_one_call():
    env, actor = setup()
    maml = MAML(actor)
    params = maml.expand(N_TASKS).apply(lambda p: p + 0.3 * torch.randn_like(p))
    policy = TaskPolicy(maml.task_actor, params)
    td = env.reset()
    from torchrl.envs import ExplorationType, set_exploration_type

    with set_exploration_type(ExplorationType.DETERMINISTIC):
        out = policy(td.clone())
        for i in range(N_TASKS):
            one = TaskPolicy(maml.task_actor, params[i : i + 1])(td[i * K : (i + 1) * K].clone())
            for key in actor.dist_sample_keys:
                torch.testing.assert_close(out[key][i * K : (i + 1) * K], one[key])
    sampled = policy(td.clone())
    assert set(actor.dist_sample_keys) <= set(sampled.keys(True, True))
    assert not set(actor.log_prob_keys) & set(sampled.keys(True, True))  # nothing reads them
    with pytest.raises(ValueError, match="multiple of the 3 tasks"):
        policy(td[:4].clone())


def test_the_compiled_forward_without_gradients_is_the_eager_one_up_to_rounding():
    env, actor = setup()
    maml = MAML(actor)
    params = maml.expand(N_TASKS).apply(lambda p: p + 0.3 * torch.randn_like(p))
    with torch.no_grad():
        rollout = env.rollout(T, TaskPolicy(maml.task_actor, params), break_when_any_done=False)
    td = rollout.reshape(N_TASKS, -1)
    with torch.no_grad():
        eager = maml.task_actor.dist_params(params, td)
        maml.task_actor.compile_without_grad()
        compiled = maml.task_actor.dist_params(params, td)
        again = maml.task_actor.dist_params(maml.expand(N_TASKS), td)
    reference = maml.task_actor._vmapped(
        maml.expand(N_TASKS).to_dict(), td.select(*maml.task_actor.in_keys)
    )
    for key in eager["params"].keys(True, True):
        torch.testing.assert_close(compiled["params", key], eager["params", key], rtol=1e-6,
                                   atol=1e-6)  # fmt: skip
        torch.testing.assert_close(again["params", key], reference["params", key], rtol=1e-6,
                                   atol=1e-6)  # fmt: skip
    # with gradients the forward stays eager (the inner step's double backward)
    leaf = leaves(params)
    loc = maml.task_actor.dist_params(leaf, td)["params", "move", "loc"]
    weights = [v for k, v in leaf.items() if k.endswith("weight")]
    first = torch.autograd.grad(loc.pow(2).sum(), weights, create_graph=True, allow_unused=True)
    first = next(g for g in first if g is not None)
    assert first.grad_fn is not None  # a compiled forward has no double backward


def test_an_inner_step_lowers_the_inner_loss_and_leaves_theta_untouched():
    env, actor = setup()
    maml = MAML(actor, alpha=0.01)
    before = {k: v.clone() for k, v in actor.state_dict().items()}
    pre = collect(env, maml, maml.expand(N_TASKS))
    adaptation = Adaptation()
    adapted = maml.inner_step(maml.expand(N_TASKS), pre, adaptation, keep_graph=True)
    with torch.no_grad():
        after = maml.inner_loss(adapted, pre)
    assert (after < adaptation.losses[0]).all()
    MetaTRPO().meta_gradient(maml, adaptation, collect(env, maml, adapted))
    for key, value in actor.state_dict().items():
        torch.testing.assert_close(value, before[key], rtol=0, atol=0)
    assert all(isinstance(p, torch.nn.Parameter) and p.requires_grad for p in actor.parameters())
    assert all(p.grad is None for p in actor.parameters())


def objective(maml, batches, post, old_lp, x):
    """The post-adaptation surrogate at flat meta-parameters ``x`` (re-adapted on the inner
    ``batches``, no graph)."""
    params = list(maml.meta_parameters.values())
    start = get_flat_params(params)
    set_flat_params(params, x)
    adapted = maml.adapt(maml.expand(N_TASKS), batches, keep_graph=False).final
    with torch.no_grad():
        dist = maml.task_actor.dist(adapted, post.data)
        lp = maml.task_actor.log_probs(dist, post.data)
        value = (sum(lp[h] - old_lp[h] for h in old_lp).exp() * post.advantage).mean()
    set_flat_params(params, start)
    return value.item()


@pytest.mark.parametrize("inner_steps", [1, 2])
def test_second_order_meta_gradient_matches_finite_differences_and_first_order_does_not(
    inner_steps,
):
    env, actor = setup()
    maml = MAML(actor, alpha=0.5, inner_steps=inner_steps)
    batches, adaptation, post = adapted_phases(env, maml, double=True)
    with torch.no_grad():
        old = maml.task_actor.dist(adaptation.final, post.data)
        old_lp = maml.task_actor.log_probs(old, post.data)
    second = MetaTRPO().meta_gradient(maml, adaptation, post)
    maml.first_order = True
    first = MetaTRPO().meta_gradient(maml, adaptation, post)
    x = get_flat_params(list(maml.meta_parameters.values()))
    gen = torch.Generator().manual_seed(1)
    eps = 1e-5
    for _ in range(3):
        d = torch.randn(x.shape, generator=gen, dtype=x.dtype)
        fd = (objective(maml, batches, post, old_lp, x + eps * d)
              - objective(maml, batches, post, old_lp, x - eps * d)) / (2 * eps)  # fmt: skip
        assert second @ d == pytest.approx(fd, rel=1e-4, abs=1e-9)
    assert not torch.allclose(first, second, rtol=1e-3)


@pytest.mark.parametrize("first_order", [False, True])
def test_vmapped_and_looped_meta_gradients_agree(first_order):
    env, actor = setup()
    grads = []
    for vectorize in (True, False):
        torch.manual_seed(3)
        env.set_seed(3)
        maml = MAML(actor, alpha=0.3, first_order=first_order, vectorize=vectorize)
        _, adaptation, post = phases(env, maml)
        grads.append(MetaTRPO().meta_gradient(maml, adaptation, post))
    torch.testing.assert_close(grads[0], grads[1], rtol=1e-4, atol=1e-7)


def meta_kl_hvp(maml, pre, post, old, v, shift=None):
    """``H v`` for the Hessian in ``theta`` of the mean KL of the adapted policies against
    ``old`` on ``post``'s rows, adapting on ``pre`` with a graph (plus a constant per-task
    ``shift`` of the adapted parameters), by double backpropagation through the adaptation."""
    theta = maml.meta_parameters.apply(lambda p: p.detach().clone().requires_grad_())
    start = theta.expand(N_TASKS)
    loss = maml.inner_loss(start, pre)
    grads = torch.autograd.grad(loss.sum(), list(start.values()), create_graph=True)
    adapted = start.apply(lambda p, g: p - maml.alpha * g, unflat(flat_list(grads), start))
    if shift is not None:
        adapted = adapted.apply(lambda p, s: p + s, shift)
    new = maml.task_actor.dist(adapted, post.data)
    value = sum(k.mean() for k in head_kls(old, new).values())
    grad = torch.autograd.grad(value, list(theta.values()), create_graph=True)
    return flat_list(torch.autograd.grad(flat_list(grad) @ v, list(theta.values())))


def test_meta_fisher_product_is_the_hessian_of_the_meta_kl():
    env, actor = setup()
    maml = MAML(actor, alpha=0.5)
    pre, adaptation, post = phases(env, maml, double=True)
    damping = 0.1
    fvp, _ = MetaTRPO(fisher_fraction=1.0, damping=damping).fisher_product(
        maml, adaptation, [pre], post
    )
    with torch.no_grad():
        old = maml.task_actor.dist(adaptation.final, post.data)
    v = torch.randn(flat(maml.meta_parameters).shape, dtype=torch.float64)
    hv = meta_kl_hvp(maml, pre, post, old, v)
    torch.testing.assert_close(fvp(v) - damping * v, hv, rtol=1e-5, atol=1e-9)


def test_meta_fisher_product_on_a_fraction_of_the_rows_is_its_exact_form_on_those_rows():
    """With ``fisher_fraction`` 0.5, ``mean_i J_i^T F_i J_i v``: ``F_i`` at the adapted
    parameters on the drawn half of the post rows, ``J_i`` through the inner Hessian on the
    drawn half of the inner rows; the Hessian of the KL adapting on those inner rows, shifted
    to the adapted parameters (where the KL's gradient vanishes)."""
    env, actor = setup()
    maml = MAML(actor, alpha=0.5)
    pre, adaptation, post = phases(env, maml, double=True)
    outer = MetaTRPO(fisher_fraction=0.5, damping=0.1)
    torch.manual_seed(7)
    fvp, _ = outer.fisher_product(maml, adaptation, [pre], post)
    torch.manual_seed(7)
    sub_post, (sub_pre,) = outer.fisher_rows(maml, [pre], post)
    assert sub_post.advantage.shape[1] == round(post.advantage.shape[1] / 2)
    on_sub = maml.adapt(maml.expand(N_TASKS), [sub_pre], keep_graph=False).final
    shift = adaptation.final.apply(lambda a, b: a - b, on_sub)
    with torch.no_grad():
        old = maml.task_actor.dist(adaptation.final, sub_post.data)
    v = torch.randn(flat(maml.meta_parameters).shape, dtype=torch.float64)
    hv = meta_kl_hvp(maml, sub_pre, sub_post, old, v, shift)
    torch.testing.assert_close(fvp(v) - outer.damping * v, hv, rtol=1e-5, atol=1e-9)
    with torch.no_grad():
        old_whole = maml.task_actor.dist(adaptation.final, post.data)
    whole = meta_kl_hvp(maml, pre, post, old_whole, v)
    assert not torch.allclose(hv, whole, rtol=1e-2)  # the fraction is a real subsample


def flat_list(tensors):
    return torch.cat([t.reshape(-1) for t in tensors])


@pytest.mark.parametrize("kl_constraint", ["joint", "per_head", "separate"])
@pytest.mark.parametrize("first_order", [False, True])
def test_outer_step_improves_the_post_adaptation_surrogate_within_the_trust_region(
    kl_constraint, first_order
):
    env, actor = setup()
    maml = MAML(actor, alpha=0.3, first_order=first_order)
    pre, adaptation, post = phases(env, maml)
    before = get_flat_params(list(maml.meta_parameters.values()))
    outer = MetaTRPO(max_kl=0.01, kl_constraint=kl_constraint, fisher_fraction=0.5)
    report = outer.step(maml, adaptation, [pre], post)
    after = get_flat_params(list(maml.meta_parameters.values()))
    assert report["accepted"] == 1.0
    assert report["skipped_gradient"] == report["skipped_curvature"] == 0.0
    assert report["surrogate_after"] > report["surrogate_before"]
    assert not torch.equal(before, after)
    bound = 2 * outer.max_kl if kl_constraint == "separate" else outer.max_kl
    heads = [v for k, v in report.items() if k.startswith("kl_")]
    assert (max(heads) if kl_constraint == "per_head" else report["kl"]) <= bound + 1e-6
    assert report["step_norm"] > 0 and report["grad_norm"] > 0


def test_a_zero_advantage_outer_step_changes_nothing():
    env, actor = setup()
    maml = MAML(actor)
    pre, adaptation, post = phases(env, maml)
    post.advantage = torch.zeros_like(post.advantage)
    before = get_flat_params(list(maml.meta_parameters.values()))
    report = MetaTRPO().step(maml, adaptation, [pre], post)
    assert report["accepted"] == 0.0 and report["backtracks"] == 0.0
    assert (report["skipped_gradient"], report["skipped_curvature"]) == (1.0, 0.0)
    torch.testing.assert_close(get_flat_params(list(maml.meta_parameters.values())), before,
                               rtol=0, atol=0)  # fmt: skip


@pytest.mark.parametrize("kl_constraint", ["joint", "separate"])
def test_an_outer_step_without_positive_curvature_is_skipped(monkeypatch, kl_constraint):
    from uav_torchrl.meta import trpo

    env, actor = setup()
    maml = MAML(actor)
    pre, adaptation, post = phases(env, maml)
    monkeypatch.setattr(trpo, "natural_step", lambda *args: None)  # no usable quadratic
    report = MetaTRPO(kl_constraint=kl_constraint).step(maml, adaptation, [pre], post)
    assert report["accepted"] == 0.0 and report["step_norm"] == 0.0
    assert (report["skipped_gradient"], report["skipped_curvature"]) == (0.0, 1.0)


def test_bad_options_name_the_field():
    _, actor = setup()
    with pytest.raises(ValueError, match=r"alpha=-1 out of range"):
        MAML(actor, alpha=-1)
    with pytest.raises(ValueError, match=r"inner_steps=0 out of range"):
        MAML(actor, inner_steps=0)
    with pytest.raises(ValueError, match=r"kl_constraint='both' is unknown"):
        MetaTRPO(kl_constraint="both")
    # the flat layout round-trips
    meta = MAML(actor).meta_parameters
    torch.testing.assert_close(flat(unflat(flat(meta), meta)), flat(meta))


def test_an_adaptation_that_turns_non_finite_names_the_step_and_the_tasks():
    from uav_torchrl.meta.adaptation import check_adapted

    _, actor = setup()
    params = MAML(actor).expand(N_TASKS).clone()
    check_adapted(params, 1, 0.1)  # finite: nothing to say
    key = next(iter(params.keys(include_nested=True, leaves_only=True)))
    params[key][1] = float("nan")
    message = r"inner step k=3 with alpha=0.1 left the parameters of task\(s\) \[1\] non-finite"
    with pytest.raises(ValueError, match=message):
        check_adapted(params, 3, 0.1)
