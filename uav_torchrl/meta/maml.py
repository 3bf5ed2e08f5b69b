"""MAML (Finn et al. 2017) around an actor: per-task parameters as a stacked ``[I]``
TensorDict, the paper's inner REINFORCE step (``eq:inner_updata`` with the losses
``eq:loss_d_inner`` + ``eq:loss_c_inner``), and the Jacobian products of the adaptation that the
second-order outer step needs.

The inner loss of task ``i`` is ``-(1 / KT) sum log pi(a | s; theta_i) A`` over its ``K``
trajectories (the paper writes it without the minus sign; its update ``theta - alpha grad L``
needs it), the log-probability summed over the heads, so it is the sum of the paper's discrete
and continuous losses. It is plain autodiff of the REINFORCE loss (MAML's own estimator): the
dependence of the pre-update sampling distribution on ``theta`` is not differentiated (ProMP's
LVC or DiCE would add it).

The adaptation ``theta_i = theta - alpha g_i(theta)`` has the Jacobian ``J_i = I - alpha H_i``
(``H_i`` the Hessian of task ``i``'s inner loss; one factor per inner step). Each step keeps its
inner gradient's graph at a detached start, so ``H_i u`` is one backward through that graph for
all tasks at once (:meth:`MAML.hvp`); ``J v`` and ``J^T w`` chain them
(:meth:`MAML.jvp`, :meth:`MAML.vjp`).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor, nn

from uav_torchrl.errors import check_bool, check_number
from uav_torchrl.meta.policy import TaskActor


@dataclass
class Batch:
    """One phase's data of ``I`` tasks: the rows ``[I, M]`` (actor inputs and actions) and their
    advantages ``[I, M]``."""

    data: TensorDictBase
    advantage: Tensor

    def subsample(self, fraction: float, generator: torch.Generator | None = None) -> Batch:
        """The same random ``fraction`` of each task's rows (at least one)."""
        m = self.data.batch_size[1]
        keep = max(1, round(m * fraction))
        if keep >= m:
            return self
        idx = torch.randperm(m, generator=generator, device="cpu")[:keep].to(self.advantage.device)
        return Batch(self.data[:, idx], self.advantage[:, idx])


@dataclass
class Adaptation:
    """The inner steps of ``I`` tasks: where each step started (``[I]`` parameters), its inner
    gradient (with its graph when kept, for Hessian-vector products), its loss ``[I]``, and the
    adapted parameters (detached)."""

    starts: list[TensorDictBase] = field(default_factory=list)
    grads: list[TensorDictBase] = field(default_factory=list)
    losses: list[Tensor] = field(default_factory=list)
    rows: list[int] = field(default_factory=list)  # rows of the batch of each step
    final: TensorDictBase | None = None


class MAML(nn.Module):
    """Per-task adaptation of an actor that :func:`~uav_torchrl.modules.make_actor` builds.

    Args:
        actor: the actor; its parameters are the meta-parameters ``theta``.
        alpha: the inner step size ``alpha1`` (paper Table II: 0.1).
        inner_steps: inner steps per task (each on trajectories of the policy it starts from).
        first_order: drop the inner steps' Hessians from the meta-gradient and the Fisher
            (``J = I``).
        vectorize: evaluate the tasks' parameters in one ``vmap``-ed call (default) or in a loop.
    """

    def __init__(self, actor: nn.Module, *, alpha: float = 0.1, inner_steps: int = 1,
                 first_order: bool = False, vectorize: bool = True) -> None:  # fmt: skip
        super().__init__()
        check_number("alpha", alpha, 0.0, low_open=True, high_open=True)
        check_number("inner_steps", inner_steps, 1, integer=True)
        check_bool("first_order", first_order)
        check_bool("vectorize", vectorize)
        self.actor = actor
        self.alpha, self.inner_steps, self.first_order = alpha, inner_steps, first_order
        self.task_actor = TaskActor(actor, vectorize)
        self.passes = 0.0  # forward+backward-equivalents of the actor on one phase (see count)
        self._phase_rows = 1

    @property
    def meta_parameters(self) -> TensorDict:
        """``theta`` (storage shared with the actor)."""
        return self.task_actor.meta_parameters()

    def expand(self, n: int) -> TensorDictBase:
        """``theta`` for ``n`` tasks, detached (what the pre-adaptation phase acts with)."""
        return self.meta_parameters.detach().expand(n)

    # -- cost accounting ----------------------------------------------------------------------
    def set_phase_rows(self, rows: int) -> None:
        """The rows of one phase (``I K T``): the unit of :attr:`passes`."""
        self._phase_rows = rows

    def count(self, rows: int, kind: str) -> None:
        """Adds ``rows`` rows' worth of ``kind`` to :attr:`passes`: a forward is 1/3 of a
        forward+backward, a backward 2/3, a gradient 1, a Hessian-vector product 2 (Pearlmutter
        1994)."""
        weight = {"forward": 1 / 3, "backward": 2 / 3, "gradient": 1.0, "hvp": 2.0}[kind]
        self.passes += weight * rows / self._phase_rows

    # -- inner loop ---------------------------------------------------------------------------
    def inner_loss(self, params: TensorDictBase, batch: Batch) -> Tensor:
        """``-(1 / M) sum_m log pi(a_m | s_m; theta_i) A_m`` of each task ``[I]``."""
        dist = self.task_actor.dist(params, batch.data)
        log_prob = sum(self.task_actor.log_probs(dist, batch.data).values())
        return -(log_prob * batch.advantage).mean(-1)

    def inner_step(self, params: TensorDictBase, batch: Batch, adaptation: Adaptation,
                   keep_graph: bool) -> TensorDictBase:  # fmt: skip
        """One inner step of every task from ``params`` ``[I]`` on its own rows, recorded in
        ``adaptation``; returns the new parameters (detached). With ``keep_graph`` the inner
        gradient keeps its graph (second order)."""
        start = leaves(params)
        loss = self.inner_loss(start, batch)
        grads = self._grad(loss.sum(), start, create_graph=keep_graph)
        self.count(batch.advantage.numel(), "gradient")
        adapted = start.detach().apply(lambda p, g: p - self.alpha * g.detach(), grads)
        adaptation.starts.append(start)
        adaptation.grads.append(grads)
        adaptation.losses.append(loss.detach())
        adaptation.rows.append(batch.advantage.numel())
        adaptation.final = adapted
        return adapted

    def adapt(self, params: TensorDictBase, batches: list[Batch], keep_graph: bool) -> Adaptation:
        """Every inner step from ``params`` ``[I]`` on the recorded ``batches`` (one per step)."""
        adaptation = Adaptation()
        for batch in batches:
            params = self.inner_step(params, batch, adaptation, keep_graph)
        return adaptation

    def graphs_on(self, adaptation: Adaptation, batches: list[Batch]) -> Adaptation:
        """The inner gradients at the same starts on other rows (a subsample), with graphs: the
        Hessians of a cheaper Jacobian (the Fisher's preconditioner)."""
        out = Adaptation(final=adaptation.final)
        for start, batch in zip(adaptation.starts, batches, strict=True):
            leaf = leaves(start)
            loss = self.inner_loss(leaf, batch)
            out.starts.append(leaf)
            out.grads.append(self._grad(loss.sum(), leaf, create_graph=True))
            out.losses.append(loss.detach())
            out.rows.append(batch.advantage.numel())
            self.count(batch.advantage.numel(), "gradient")
        return out

    # -- Jacobian products of the adaptation --------------------------------------------------
    def hvp(self, adaptation: Adaptation, step: int, u: TensorDictBase) -> TensorDictBase:
        """``H_i u_i`` for every task, the Hessian of the inner loss at step ``step``'s start."""
        grads, start = adaptation.grads[step], adaptation.starts[step]
        pairs = [(g, x) for g, x in zip(_leaves(grads), _leaves(u), strict=True) if g.requires_grad]
        out = torch.autograd.grad([g for g, _ in pairs], list(_leaves(start)),
                                  grad_outputs=[x for _, x in pairs], retain_graph=True,
                                  allow_unused=True)  # fmt: skip
        out = [
            torch.zeros_like(p) if h is None else h
            for h, p in zip(out, _leaves(start), strict=True)
        ]
        self.count(adaptation.rows[step], "hvp")
        return _like(start, out)

    def jvp(self, adaptation: Adaptation, v: TensorDictBase) -> TensorDictBase:
        """``J v``: ``v`` ``[I]`` through the inner steps, first to last (``J = I`` in first
        order)."""
        if self.first_order:
            return v
        for step in range(len(adaptation.grads)):
            v = v.apply(lambda a, b: a - self.alpha * b, self.hvp(adaptation, step, v))
        return v

    def vjp(self, adaptation: Adaptation, w: TensorDictBase) -> TensorDictBase:
        """``J^T w``: ``w`` ``[I]`` back through the inner steps, last to first."""
        if self.first_order:
            return w
        for step in reversed(range(len(adaptation.grads))):
            w = w.apply(lambda a, b: a - self.alpha * b, self.hvp(adaptation, step, w))
        return w

    # -- helpers ------------------------------------------------------------------------------
    @staticmethod
    def _grad(output: Tensor, params: TensorDictBase, create_graph: bool) -> TensorDictBase:
        grads = torch.autograd.grad(output, list(_leaves(params)), create_graph=create_graph,
                                    allow_unused=True)  # fmt: skip
        grads = [torch.zeros_like(p) if g is None else g
                 for g, p in zip(grads, _leaves(params), strict=True)]  # fmt: skip
        return _like(params, grads)


def leaves(params: TensorDictBase) -> TensorDictBase:
    """Detached copies of ``params`` that require grad: the start of a graph."""
    return params.detach().apply(lambda p: p.clone().requires_grad_())


def _leaves(td: TensorDictBase) -> Iterator[Tensor]:
    return iter(td.values(include_nested=True, leaves_only=True))


def _like(td: TensorDictBase, tensors: list[Tensor] | tuple[Tensor, ...]) -> TensorDictBase:
    """A TensorDict with ``td``'s keys and batch size holding ``tensors`` (in ``td``'s order)."""
    keys = list(td.keys(include_nested=True, leaves_only=True))
    return TensorDict(dict(zip(keys, tensors, strict=True)), batch_size=td.batch_size)


def flat(td: TensorDictBase) -> Tensor:
    """The leaves of ``td`` as one vector (each leaf whole, in order)."""
    return torch.cat([t.reshape(-1) for t in _leaves(td)])


def unflat(vector: Tensor, like: TensorDictBase) -> TensorDictBase:
    """The inverse of :func:`flat` for a TensorDict shaped like ``like``."""
    leaves = list(_leaves(like))
    chunks = vector.split([t.numel() for t in leaves])
    return _like(like, [c.view_as(t) for c, t in zip(chunks, leaves, strict=True)])
