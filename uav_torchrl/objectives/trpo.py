"""Trust Region Policy Optimization as a TorchRL ``LossModule`` (Schulman et al. 2015), with the
per-head trust region of CADRL (paper IV-B.1, eqs. ``loss_discrete_actor``/``loss_continu_actor``).

The actor step is not a gradient step, so :class:`TRPOLoss` has :meth:`TRPOLoss.update_actor`
(natural gradient by conjugate gradient on the exact Fisher-vector product, scaled to the trust
region, then a backtracking line search); ``forward`` returns the usual ``loss_*`` terms and
diagnostics; the critic is regressed separately on the GAE targets with :meth:`critic_loss`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import torch
import torch.distributions as D
from tensordict import (
    NestedKey,
    TensorDict,
    TensorDictBase,
    TensorDictParams,
    is_tensor_collection,
    unravel_key,
)
from tensordict.nn import (
    CompositeDistribution,
    ProbabilisticTensorDictSequential,
    TensorDictModule,
)
from torch import Tensor
from torchrl.objectives import LossModule
from torchrl.objectives.utils import ValueEstimators, dispatch_value_estimator

from uav_torchrl.errors import check_bool, check_choice, check_number
from uav_torchrl.objectives.functional import (
    GaussNewtonFisher,
    HessianFisher,
    LineSearchResult,
    backtracking_line_search,
    explained_variance,
    flat_grad,
    get_flat_params,
    natural_step,
    set_flat_params,
)
from uav_torchrl.objectives.heads import head_entropies, head_groups, head_kls, head_log_probs

KLConstraint = Literal["joint", "per_head", "separate"]
FVPMethod = Literal["gauss_newton", "double_backprop"]
# Where a problem ended: the policy there with its graph (None when not kept), and detached.
Ended = tuple[D.Distribution | None, D.Distribution]


class TRPOLoss(LossModule):
    """TRPO (Schulman et al. 2015) for a (possibly composite) stochastic actor and a critic.

    Args:
        actor_network: a probabilistic actor (e.g. :func:`uav_torchrl.modules.make_actor`).
        critic_network: ``V(s)`` writing ``"state_value"``.
        max_kl: trust-region radius ``epsilon`` (SPEC 4: 0.01).
        damping: added to the Fisher, ``F + damping I``, in CG and in the step scale.
        cg_iters: conjugate-gradient iterations.
        backtrack_iters, backtrack_coeff: line-search tries and shrink factor.
        accept_ratio: minimum actual / expected improvement for a step to be accepted.
        fisher_fraction: share of the batch (a random subset) on which the Fisher-vector
            products are computed; 1 is the whole batch. The products dominate the update's
            cost, and a subsampled Fisher is the usual remedy (rllab's ``subsample_factor``).
        kl_constraint: ``"joint"``, the mean KL of the whole policy ``<= max_kl``; or
            ``"per_head"``, the paper's constraint on each head: every head's KL ``<= max_kl`` in
            the line search, the step scaled so that the largest per-head quadratic KL is
            ``max_kl``; or ``"separate"``, the paper's Algorithm 1: one TRPO problem per actor
            (the continuous heads, then the discrete heads, see :func:`head_groups`), solved in
            turn, each maximising its own heads' ratio within a whole-policy ``KL <= max_kl``
            of where it starts, so the discrete actor does not wait on the continuous one's
            budget. After both the whole KL is at most ``(sqrt(KL_1) + sqrt(KL_2))^2 <= 4
            max_kl`` to second order, about ``2 max_kl`` when the two steps hardly interact.
        fvp: how the exact Fisher-vector products are computed: ``"gauss_newton"``, ``J^T H J v``
            through the distribution's parameters (:class:`GaussNewtonFisher`; the per-head
            quadratics of ``per_head`` come from one product), or ``"double_backprop"``, the
            Hessian-vector product of the KL (TRPO appendix C.1). Both are the KL's Hessian at the
            current parameters; ``gauss_newton`` needs an actor whose distribution is built from
            its network's outputs (``get_dist_params``), and falls back otherwise.
        critic_coef: weight of ``loss_critic``.
        entropy_coef: weight of an entropy bonus in the surrogate (0: none).
        normalize_advantage: standardise the advantages over the batch in
            :meth:`update_actor` (their scale leaves the step unchanged, their mean does not).

    Keys: the batch carries the actor's inputs, the action leaves, their log-probs at collection
    (``sample_log_prob``, one key per leaf, summed), ``"advantage"`` and ``"value_target"``
    (written by the GAE estimator when absent), shapes ``[*B]`` or ``[*B, 1]``. Advantages are
    used as given: scaling them leaves the TRPO step unchanged (it is rescaled to the region).
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys of the loss (``set_keys`` changes them).

        Attributes:
            advantage: GAE advantage ``[*B, 1]``.
            value_target: critic target ``[*B, 1]``.
            value: critic output ``[*B, 1]``.
            sample_log_prob: log-prob key(s) of the action at collection, one per leaf; the
                joint log-prob is their sum. Set from the actor's ``log_prob_keys``.
            action: action key(s). Set from the actor's ``dist_sample_keys``.
            reward, done, terminated: used by the value estimator.
        """

        advantage: NestedKey = "advantage"
        value_target: NestedKey = "value_target"
        value: NestedKey = "state_value"
        sample_log_prob: NestedKey | list[NestedKey] = "action_log_prob"
        action: NestedKey | list[NestedKey] = "action"
        reward: NestedKey = "reward"
        done: NestedKey = "done"
        terminated: NestedKey = "terminated"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    default_value_estimator = ValueEstimators.GAE

    actor_network: ProbabilisticTensorDictSequential
    actor_network_params: TensorDictParams
    target_actor_network_params: TensorDictParams
    critic_network: TensorDictModule
    critic_network_params: TensorDictParams
    target_critic_network_params: TensorDictParams

    def __init__(
        self,
        actor_network: ProbabilisticTensorDictSequential,
        critic_network: TensorDictModule,
        *,
        max_kl: float = 0.01,
        damping: float = 0.1,
        cg_iters: int = 10,
        backtrack_iters: int = 10,
        backtrack_coeff: float = 0.5,
        accept_ratio: float = 0.1,
        fisher_fraction: float = 1.0,
        kl_constraint: KLConstraint = "joint",
        fvp: FVPMethod = "gauss_newton",
        critic_coef: float = 1.0,
        entropy_coef: float = 0.0,
        normalize_advantage: bool = False,
    ) -> None:
        check_choice("kl_constraint", kl_constraint, ("joint", "per_head", "separate"))
        check_choice("fvp", fvp, ("gauss_newton", "double_backprop"))
        check_number("max_kl", max_kl, 0.0, low_open=True, high_open=True)
        check_number("damping", damping, 0.0, high_open=True)
        check_number("cg_iters", cg_iters, 1, integer=True)
        check_number("backtrack_iters", backtrack_iters, 1, integer=True)
        check_number("backtrack_coeff", backtrack_coeff, 0.0, 1.0, low_open=True, high_open=True)
        check_number("accept_ratio", accept_ratio, 0.0)  # inf: no step is ever accepted
        check_number("fisher_fraction", fisher_fraction, 0.0, 1.0, low_open=True)
        check_number("critic_coef", critic_coef, 0.0, high_open=True)
        check_number("entropy_coef", entropy_coef, 0.0, high_open=True)
        check_bool("normalize_advantage", normalize_advantage)
        super().__init__()
        self._in_keys: list[NestedKey] | None = None
        self.convert_to_functional(actor_network, "actor_network")
        self.convert_to_functional(critic_network, "critic_network")
        self.max_kl, self.damping, self.cg_iters = max_kl, damping, cg_iters
        self.backtrack_iters, self.backtrack_coeff = backtrack_iters, backtrack_coeff
        self.accept_ratio, self.kl_constraint = accept_ratio, kl_constraint
        self.fisher_fraction = fisher_fraction
        split = hasattr(actor_network, "get_dist_params") and not getattr(
            actor_network, "return_composite", False
        )  # the distribution is built from the network's outputs
        self.fvp = fvp if split else "double_backprop"
        self.critic_coef, self.entropy_coef = critic_coef, entropy_coef
        self.normalize_advantage = normalize_advantage
        log_prob_keys, action_keys = actor_network.log_prob_keys, actor_network.dist_sample_keys
        single = len(log_prob_keys) == 1
        self.set_keys(
            sample_log_prob=log_prob_keys[0] if single else log_prob_keys,
            action=action_keys[0] if single else action_keys,
        )

    # -- keys and value estimator -------------------------------------------------------------
    @property
    def in_keys(self) -> list[NestedKey]:
        if self._in_keys is None:
            self._set_in_keys()
        return self._in_keys

    @property
    def out_keys(self) -> list[NestedKey]:
        return ["loss_objective", "loss_critic", "kl", "entropy", "explained_variance"]

    def _set_in_keys(self) -> None:
        keys, critic = self.tensor_keys, self.critic_network.in_keys
        produced = [_as_tuple(k) for k in self.actor_network.out_keys]
        actor = [  # "params" is read by the sampler but written by the actor itself
            k for k in self.actor_network.in_keys if not any(_is_prefix(k, o) for o in produced)
        ]
        action, log_prob = _as_list(keys.action), _as_list(keys.sample_log_prob)
        following = [*critic, keys.reward, keys.done, keys.terminated]
        nested = [unravel_key(("next", k)) for k in following]
        self._in_keys = list(dict.fromkeys([*actor, *critic, *action, *log_prob, *nested]))

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        if self._value_estimator is not None:
            keys = self.tensor_keys
            self._value_estimator.set_keys(
                advantage=keys.advantage, value_target=keys.value_target, value=keys.value,
                reward=keys.reward, done=keys.done, terminated=keys.terminated,
            )  # fmt: skip
        self._set_in_keys()

    def make_value_estimator(
        self, value_type: ValueEstimators | None = None, **hyperparams
    ) -> TRPOLoss:
        """Builds the advantage estimator, by default GAE with ``gamma=0.99, lmbda=0.95`` (SPEC
        4) on this loss's critic; ``hyperparams`` override the defaults."""
        value_type, hp = self._prepare_value_estimator_kwargs(value_type, **hyperparams)
        if value_type is None:
            return self
        dispatch_value_estimator(
            self,
            value_type,
            supported={ValueEstimators.GAE, ValueEstimators.TDLambda, ValueEstimators.TD0},
            **hp,
        )
        self._forward_value_estimator_keys()
        return self

    # -- pieces ---------------------------------------------------------------------------------
    def _advantage(self, tensordict: TensorDictBase) -> Tensor:
        """The advantage ``[*B, 1]`` or ``[*B]``, computed (and written) by the value estimator
        when the batch has none."""
        if self.tensor_keys.advantage not in tensordict.keys(True):
            with torch.no_grad():
                self.value_estimator(tensordict)
        return tensordict.get(self.tensor_keys.advantage)

    def _actor_params(self) -> list[Tensor]:
        return [p for p in self.actor_network_params.values(True, True) if p.requires_grad]

    def _dist(self, tensordict: TensorDictBase) -> D.Distribution:
        with self.actor_network_params.to_module(self.actor_network):
            inputs = tensordict.select(*self.actor_network.in_keys, strict=False)
            return self.actor_network.get_dist(inputs)

    def _outputs(self, tensordict: TensorDictBase) -> TensorDictBase:
        """The distribution's parameters on the batch (the network's outputs)."""
        with self.actor_network_params.to_module(self.actor_network):
            inputs = tensordict.select(*self.actor_network.in_keys, strict=False)
            return self.actor_network.get_dist_params(inputs)

    def _forward(self, tensordict: TensorDictBase) -> tuple[D.Distribution, D.Distribution]:
        """The policy at the current parameters on the batch, with its graph, and the same
        policy detached (the reference of a KL from here), from one forward pass."""
        if self.fvp == "double_backprop":
            with torch.no_grad():
                detached = self._dist(tensordict)
            return self._dist(tensordict), detached
        out = self._outputs(tensordict)
        build = self.actor_network.build_dist_from_params
        return build(out), build(out.detach())

    def _fisher(self, td: TensorDictBase, start: D.Distribution | None) -> Callable:
        """The Fisher-vector product ``v -> (F + damping I) v`` at the current parameters, on a
        random ``fisher_fraction`` of the batch (the whole batch at 1), with ``quadratics(v)``:
        ``v^T (F_h + damping I) v`` per head. ``start`` is the detached policy at the current
        parameters on ``td``, when the caller has it."""
        params = self._actor_params()
        if self.fisher_fraction < 1.0:
            n = td.numel()
            keep = max(1, round(n * self.fisher_fraction))
            inputs = td.select(*self.actor_network.in_keys, strict=False).reshape(-1)
            td, start = inputs[torch.randperm(n, device=td.device)[:keep]], None
        if self.fvp == "double_backprop":
            if start is None:
                with torch.no_grad():
                    start = self._dist(td)
            return HessianFisher(
                lambda: {k: v.mean() for k, v in head_kls(start, self._dist(td)).items()},
                params, self.damping,
            )  # fmt: skip
        build = self.actor_network.build_dist_from_params
        return output_fisher(self._outputs(td), params, build, self.damping)

    def _log_prob(self, dist: D.Distribution, tensordict: TensorDictBase) -> Tensor:
        """Joint log-prob of the batch's action ``[*B]``: the **sum** over the heads."""
        if not isinstance(dist, CompositeDistribution):
            return dist.log_prob(tensordict.get(self.tensor_keys.action))
        log_prob = dist.log_prob(tensordict)  # one entry per leaf
        if not is_tensor_collection(log_prob):
            return log_prob
        return sum(log_prob.values(include_nested=True, leaves_only=True))

    def _stored_log_prob(self, tensordict: TensorDictBase) -> Tensor:
        return sum(tensordict.get(k) for k in _as_list(self.tensor_keys.sample_log_prob))

    def _critic_terms(self, tensordict: TensorDictBase) -> tuple[Tensor, Tensor]:
        """``critic_coef * mean (V - V_target)^2`` (paper eq. ``critic-loss``) and ``V``."""
        target = tensordict.get(self.tensor_keys.value_target)
        with self.critic_network_params.to_module(self.critic_network):
            out = self.critic_network(tensordict.select(*self.critic_network.in_keys))
        value = out.get(self.tensor_keys.value)
        return self.critic_coef * (value - target.reshape(value.shape)).pow(2).mean(), value

    def critic_loss(self, tensordict: TensorDictBase) -> Tensor:
        """The critic's regression loss on a (mini)batch with ``value_target``, for an optimizer
        step of the critic alone (SPEC 4: Adam on minibatches of 64)."""
        return self._critic_terms(tensordict)[0]

    # -- loss -----------------------------------------------------------------------------------
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """``loss_objective`` ``-mean(r A)`` with ``r = pi / pi_collect`` from the stored
        log-probs, ``loss_critic``, (``loss_entropy`` when ``entropy_coef > 0``) and diagnostics:
        ``kl`` (the estimator ``mean((r - 1) - log r)`` of ``KL(pi_collect || pi)``, Schulman
        2020), ``entropy``, ``entropy_<head>`` and ``explained_variance``."""
        advantage = self._advantage(tensordict)
        dist = self._dist(tensordict)
        log_ratio = self._log_prob(dist, tensordict) - self._stored_log_prob(tensordict)
        ratio = log_ratio.exp()
        loss_critic, value = self._critic_terms(tensordict)
        target = tensordict.get(self.tensor_keys.value_target)
        entropies = {k: v.mean() for k, v in head_entropies(dist).items()}
        entropy = sum(entropies.values())
        out = {
            "loss_objective": -(ratio * advantage.reshape(ratio.shape)).mean(),
            "loss_critic": loss_critic,
            "kl": ((ratio - 1) - log_ratio).mean().detach(),
            "entropy": entropy.detach(),
            "explained_variance": explained_variance(value, target.reshape(value.shape)),
            **{f"entropy_{k}": v.detach() for k, v in entropies.items()},
        }
        if self.entropy_coef:
            out["loss_entropy"] = -self.entropy_coef * entropy
        return TensorDict(out, batch_size=[])

    # -- the TRPO step --------------------------------------------------------------------------
    def update_actor(self, tensordict: TensorDictBase) -> TensorDictBase:
        """One TRPO step of the actor on a batch (Schulman et al. 2015, sec. 6 and appendix C).

        Maximises ``L(theta) = mean(exp(log pi_theta - log pi_old) A)`` (``log pi`` the sum over
        the heads; ``pi_old`` the current policy, detached, so ``L = mean(A)`` at the start) subject
        to the KL constraint: ``s = CG(F, g)``, full step ``sqrt(2 max_kl / s^T F s) s`` (per head,
        see the class), then a backtracking line search keeping a step only when the surrogate
        improves and the constraint holds; otherwise the parameters are restored. A zero
        gradient (e.g. zero advantages) changes nothing.

        Returns:
            Scalars: ``kl`` and ``kl_<head>`` at the new parameters, ``surrogate_before``,
            ``surrogate_after``, ``expected_improvement`` (linear, of the full step),
            ``backtracks``, ``accepted`` (0/1), ``step_norm``, ``entropy``, ``entropy_<head>``.
        """
        td = tensordict.select(*self.in_keys, self.tensor_keys.advantage, strict=False)
        advantage = self._advantage(tensordict).detach()
        if self.normalize_advantage:
            advantage = (advantage - advantage.mean()) / (advantage.std() + 1e-8)
        params = self._actor_params()
        if self.kl_constraint == "separate":
            return self._update_heads_separately(td, advantage, params)
        current, old = self._forward(td)
        old_log_prob = self._log_prob(old, td)

        def surrogate(new: D.Distribution) -> Tensor:
            ratio = (self._log_prob(new, td) - old_log_prob).exp()
            value = (ratio * advantage.reshape(ratio.shape)).mean()
            if self.entropy_coef:
                value = value + self.entropy_coef * sum(
                    h.mean() for h in head_entropies(new).values()
                )
            return value

        value = surrogate(current)
        f0, g = value.item(), flat_grad(value, params)
        x0 = get_flat_params(params)
        step = self._full_step(td, old, g) if g.any() and g.isfinite().all() else None
        if step is None:
            return self._report(old, old, x0, x0, f0, f0, 0.0, 0, False)
        expected = (g @ step).item()
        last: list[D.Distribution] = []

        def evaluate(x: Tensor) -> tuple[float, bool]:
            set_flat_params(params, x)
            with torch.no_grad():
                new = self._dist(td)
                last[:] = [new]
                return surrogate(new).item(), self._feasible(head_kls(old, new))

        result = backtracking_line_search(
            evaluate, x0, step, expected, f0=f0, max_backtracks=self.backtrack_iters,
            coeff=self.backtrack_coeff, accept_ratio=self.accept_ratio,
        )  # fmt: skip
        set_flat_params(params, result.params)
        new = last[0] if result.accepted else old  # the last evaluation is the accepted one
        return self._report(
            old, new, x0, result.params, f0, result.objective, expected, result.backtracks,
            result.accepted,
        )  # fmt: skip

    def _update_heads_separately(
        self, td: TensorDictBase, advantage: Tensor, params: list[Tensor]
    ) -> TensorDictBase:
        """The paper's Algorithm 1: one TRPO problem per actor (the continuous heads, then the
        discrete heads), solved in turn (see ``kl_constraint``)."""
        current, old = self._forward(td)
        old_lp = head_log_probs(old, td, self.tensor_keys.action)
        x_start = get_flat_params(params)
        # the surrogate at the start is mean(A): the ratio is 1 there
        f_start, expected, backtracks, accepted = advantage.mean().item(), 0.0, 0, []
        new, forward = old, (current, old)  # the policy where the next problem starts
        groups = head_groups(old)
        for i, group in enumerate(groups):
            following = i + 1 < len(groups)
            step = self._group_step(td, old_lp, advantage, params, group, *forward,
                                    keep_graph=following)  # fmt: skip
            forward = ()  # the next one from wherever this one ended
            if step is not None:
                result, group_expected, ended = step
                expected += group_expected
                backtracks += result.backtracks
                accepted.append(result.accepted)
                if result.accepted:
                    new = ended[1]
                    forward = ended if ended[0] is not None else ()
        with torch.no_grad():
            new_lp = head_log_probs(new, td, self.tensor_keys.action)
            ratio = sum(new_lp[h] - old_lp[h] for h in old_lp).exp()
            f_end = (ratio * advantage.reshape(ratio.shape)).mean().item()
        return self._report(old, new, x_start, get_flat_params(params), f_start, f_end,
                            expected, backtracks, any(accepted))  # fmt: skip

    def _group_step(
        self, td: TensorDictBase, old_lp: dict[str, Tensor], advantage: Tensor,
        params: list[Tensor], group: list[str], current: D.Distribution | None = None,
        start: D.Distribution | None = None, *, keep_graph: bool = False,
    ) -> tuple[LineSearchResult, float, Ended] | None:  # fmt: skip
        """One actor's TRPO problem: maximise ``mean(pi_g / pi_g,old A)`` over every parameter
        (``pi_g`` the product of the group's heads), subject to the whole policy's KL from where
        this problem starts ``<= max_kl``. The whole policy's Fisher keeps the shared trunk from
        moving the other actor's heads (with only the group's own KL, a later problem's trunk
        step moved the continuous head far outside its region). Keeps the step only when the line
        search accepts it; returns the search's result, the expected improvement of the full
        step and :meth:`_forward` at the accepted parameters; None when there is no gradient.
        ``current`` and ``start`` are :meth:`_forward` at the current parameters when the caller
        has it. With ``keep_graph``, the line search's evaluations keep their graph, so that the
        accepted one is the next problem's forward pass (the policy with its graph is None
        otherwise)."""

        def surrogate(new: D.Distribution) -> Tensor:
            new_lp = head_log_probs(new, td, self.tensor_keys.action)
            ratio = sum(new_lp[h] - old_lp[h] for h in group).exp()
            return (ratio * advantage.reshape(ratio.shape)).mean()

        if current is None:
            current, start = self._forward(td)  # start: the policy this problem starts from
        value = surrogate(current)
        f0, g = value.item(), flat_grad(value, params)
        if not (g.any() and g.isfinite().all()):
            return None
        step = natural_step(self._fisher(td, start), g, self.max_kl, self.cg_iters)
        if step is None:
            return None
        x0 = get_flat_params(params)
        last: list[Ended] = []

        def evaluate(x: Tensor) -> tuple[float, bool]:
            set_flat_params(params, x)
            with torch.set_grad_enabled(keep_graph):
                pair = self._forward(td) if keep_graph else (None, self._dist(td))
            last[:] = [pair]
            with torch.no_grad():
                kl = sum(kl.mean() for kl in head_kls(start, pair[1]).values())
                return surrogate(pair[1]).item(), bool(kl <= self.max_kl)

        expected = (g @ step).item()
        result = backtracking_line_search(
            evaluate, x0, step, expected, f0=f0, max_backtracks=self.backtrack_iters,
            coeff=self.backtrack_coeff, accept_ratio=self.accept_ratio,
        )  # fmt: skip
        if not result.accepted:  # restore; an accepted step is where the last evaluation left
            set_flat_params(params, result.params)  # the parameters (and its graph valid)
        return result, expected, (last[0] if result.accepted else (None, start))

    def _full_step(self, td: TensorDictBase, old: D.Distribution, g: Tensor) -> Tensor | None:
        """``beta s`` with ``s = (F + damping I)^-1 g`` by CG and ``beta`` such that the quadratic
        KL ``1/2 beta^2 s^T (F + damping I) s`` is ``max_kl``; with ``per_head``, the largest of
        the heads' quadratic KLs (each ``F_h + damping I``, ``F = sum_h F_h``) is ``max_kl``.
        None when the curvature is not positive and finite."""
        fvp = self._fisher(td, old)
        per_head = None if self.kl_constraint == "joint" else self._largest_quadratic(fvp)
        return natural_step(fvp, g, self.max_kl, self.cg_iters, per_head)

    @staticmethod
    def _largest_quadratic(fvp: GaussNewtonFisher | HessianFisher) -> Callable[[Tensor], Tensor]:
        return lambda s: max(fvp.quadratics(s).values())

    def _feasible(self, kls: dict[str, Tensor]) -> bool:
        return within_trust_region(kls, self.max_kl, per_head=self.kl_constraint != "joint")

    @torch.no_grad()
    def _report(
        self, old: D.Distribution, new: D.Distribution, x0: Tensor, x: Tensor, f0: float,
        f: float, expected: float, backtracks: int, accepted: bool,
    ) -> TensorDictBase:  # fmt: skip
        kls = {k: v.mean() for k, v in head_kls(old, new).items()}
        entropies = {k: v.mean() for k, v in head_entropies(new).items()}
        out = {
            "kl": sum(kls.values()),
            "surrogate_before": f0,
            "surrogate_after": f,
            "expected_improvement": expected,
            "backtracks": float(backtracks),
            "accepted": float(accepted),
            "step_norm": torch.linalg.vector_norm(x - x0),
            "entropy": sum(entropies.values()),
            **{f"kl_{k}": v for k, v in kls.items()},
            **{f"entropy_{k}": v for k, v in entropies.items()},
        }
        return TensorDict({k: torch.as_tensor(v, dtype=torch.float32) for k, v in out.items()})


def output_fisher(out: TensorDictBase, params: list[Tensor],
                  build: Callable[[TensorDictBase], D.Distribution],
                  damping: float) -> GaussNewtonFisher:  # fmt: skip
    """The Gauss-Newton Fisher-vector product of a policy whose distribution ``build`` makes
    from the network's outputs ``out`` (with their graph to ``params``), at those outputs: the
    KL terms (one per head) are taken from the detached policy there."""
    keys = [k for k, v in out.items(True, True) if v.requires_grad]
    reference = out.detach()
    start = build(reference)

    def kl_terms(leaves: list[Tensor]) -> dict[str, Tensor]:
        values = reference.clone(False)
        for key, leaf in zip(keys, leaves, strict=True):
            values.set(key, leaf)
        return {k: v.mean() for k, v in head_kls(start, build(values)).items()}

    return GaussNewtonFisher([out.get(k) for k in keys], params, kl_terms, damping)


def within_trust_region(kls: dict[str, Tensor], max_kl: float, per_head: bool) -> bool:
    """Whether the mean KL of the whole policy (the sum over heads), or with ``per_head`` each
    head's mean KL, is at most ``max_kl``."""
    means = [kl.mean() for kl in kls.values()]
    if per_head:
        return all(bool(kl <= max_kl) for kl in means)
    return bool(sum(means) <= max_kl)


def _as_list(key: NestedKey | list[NestedKey]) -> list[NestedKey]:
    return list(key) if isinstance(key, list) else [key]


def _as_tuple(key: NestedKey) -> tuple[str, ...]:
    return (key,) if isinstance(key, str) else tuple(key)


def _is_prefix(key: NestedKey, of: tuple[str, ...]) -> bool:
    key = _as_tuple(key)
    return len(key) < len(of) and of[: len(key)] == key
