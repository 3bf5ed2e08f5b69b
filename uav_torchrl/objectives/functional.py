"""Pure functions of the TRPO update (Schulman et al. 2015, "Trust Region Policy Optimization",
appendix C): flat parameters and gradients, the exact Fisher-vector product (by double
backpropagation, or as the Gauss-Newton product ``J^T H J v`` through the network's outputs),
conjugate gradient, the backtracking line search, and the critic's explained variance."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import NamedTuple

import torch
from torch import Tensor
from torch.nn.utils import parameters_to_vector


def get_flat_params(params: Sequence[Tensor]) -> Tensor:
    """The parameters concatenated into one detached vector."""
    return parameters_to_vector([p.detach() for p in params])


def set_flat_params(params: Sequence[Tensor], flat: Tensor) -> None:
    """Writes ``flat`` into ``params`` in place (the tensors keep their identity)."""
    with torch.no_grad():
        for p, value in zip(params, _unflatten(flat, params), strict=True):
            p.copy_(value)


def flat_grad(
    output: Tensor,
    params: Sequence[Tensor],
    *,
    create_graph: bool = False,
    retain_graph: bool | None = None,
) -> Tensor:
    """``d output / d params`` as one vector; parameters ``output`` does not depend on get 0."""
    grads = torch.autograd.grad(
        output, list(params), create_graph=create_graph, retain_graph=retain_graph,
        allow_unused=True,
    )  # fmt: skip
    return torch.cat(
        [
            (torch.zeros_like(p) if g is None else g).reshape(-1)
            for g, p in zip(grads, params, strict=True)
        ]
    )


def fisher_vector_product(
    kl_fn: Callable[[], Tensor], params: Sequence[Tensor], damping: float
) -> Callable[[Tensor], Tensor]:
    """``v -> (F + damping I) v``, ``F`` the Hessian of the mean KL ``kl_fn()`` (evaluated at the
    current parameters against a detached old policy, where it is the Fisher information).

    Exact, by double backpropagation: ``F v = d/dtheta (dKL/dtheta . v)`` (TRPO appendix C.1). The
    KL and its gradient graph are built once and reused for every product.
    """
    grad_kl = flat_grad(kl_fn(), params, create_graph=True)

    def fvp(v: Tensor) -> Tensor:
        return flat_grad(grad_kl @ v, params, retain_graph=True) + damping * v

    return fvp


class HessianFisher:
    """The interface of :class:`GaussNewtonFisher` by double backpropagation
    (:func:`fisher_vector_product`): ``kl_terms()`` gives the mean KL terms from the current
    policy at the current parameters; its one forward pass serves every product."""

    def __init__(
        self,
        kl_terms: Callable[[], Mapping[str, Tensor]],
        params: Sequence[Tensor],
        damping: float,
    ) -> None:
        self._terms, self.params, self.damping = kl_terms(), list(params), damping
        self._fvp = fisher_vector_product(lambda: sum(self._terms.values()), self.params, damping)

    def __call__(self, v: Tensor) -> Tensor:
        return self._fvp(v)

    def quadratics(self, v: Tensor) -> dict[str, Tensor]:
        """``v^T (F_k + damping I) v`` for each KL term ``k``, one double backward each."""
        return {
            name: v @ fisher_vector_product(lambda kl=kl: kl, self.params, self.damping)(v)
            for name, kl in self._terms.items()
        }


class GaussNewtonFisher:
    """``v -> (F + damping I) v`` for the Fisher ``F`` of a policy whose distribution is a
    function of network outputs ``o(theta)``: ``F = J^T H J`` with ``J = do/dtheta`` and ``H``
    the Hessian of the mean KL in the outputs (Martens 2014; Schraudolph 2002).

    At the current parameters, where the KL is taken from the current (detached) policy, the KL
    and its gradient in ``o`` are zero, so ``J^T H J`` is the KL's whole Hessian in ``theta``:
    the same exact Fisher as :func:`fisher_vector_product`, computed with cheaper passes. ``J v``
    is the derivative in ``u`` of the linear map ``u -> J^T u`` (one graph built once, one
    backward per product), ``H`` acts on the few outputs only, and ``J^T`` is one backward
    through the outputs' retained graph, instead of a backward through a backward.

    Args:
        outputs: the network's outputs at the current parameters, with their graph.
        params: the parameters (the product's coordinates, in order).
        kl_terms: maps outputs (leaves standing in for ``outputs``) to the mean KL terms from
            the current policy (e.g. one per head); ``F`` is the Hessian of their sum.
        damping: added to the Fisher, ``F + damping I``.
    """

    def __init__(
        self,
        outputs: Sequence[Tensor],
        params: Sequence[Tensor],
        kl_terms: Callable[[list[Tensor]], Mapping[str, Tensor]],
        damping: float,
    ) -> None:
        self.params, self.damping = list(params), damping
        self.outputs = [o for o in outputs if o.requires_grad]
        self._sizes = [p.numel() for p in self.params]
        self._u = [torch.zeros_like(o, requires_grad=True) for o in self.outputs]
        transpose = torch.autograd.grad(
            self.outputs, self.params, grad_outputs=self._u, create_graph=True, allow_unused=True
        )  # J^T u, linear in u
        self._transpose = [(t, i) for i, t in enumerate(transpose) if t is not None]
        self._leaves = [o.detach().requires_grad_() for o in self.outputs]
        self._terms = kl_terms(self._leaves)
        self._term_grads: dict[str, tuple[Tensor | None, ...]] | None = None  # on first use
        total = sum(self._terms.values())
        self._grad = torch.autograd.grad(total, self._leaves, create_graph=True, allow_unused=True)

    def jvp(self, v: Tensor) -> list[Tensor]:
        """``J v``, one tensor per output."""
        chunks = v.split(self._sizes)
        jv = torch.autograd.grad(
            [t for t, _ in self._transpose], self._u,
            grad_outputs=[chunks[i].view_as(self.params[i]) for _, i in self._transpose],
            retain_graph=True, allow_unused=True,
        )  # fmt: skip
        return [torch.zeros_like(u) if g is None else g for g, u in zip(jv, self._u, strict=True)]

    def _hessian(self, grads: Sequence[Tensor | None], w: Sequence[Tensor]) -> list[Tensor]:
        """``H w`` for the KL whose output gradients (with graph) are ``grads``."""
        pairs = [(g, x, leaf) for g, x, leaf in zip(grads, w, self._leaves, strict=True)
                 if g is not None and g.requires_grad]  # fmt: skip
        if not pairs:
            return [torch.zeros_like(x) for x in w]
        hw = torch.autograd.grad(
            [g for g, _, _ in pairs], self._leaves, grad_outputs=[x for _, x, _ in pairs],
            retain_graph=True, allow_unused=True,
        )  # fmt: skip
        return [torch.zeros_like(x) if h is None else h for h, x in zip(hw, w, strict=True)]

    def __call__(self, v: Tensor) -> Tensor:
        hjv = self._hessian(self._grad, self.jvp(v))
        grads = torch.autograd.grad(
            self.outputs, self.params, grad_outputs=hjv, retain_graph=True, allow_unused=True
        )
        flat = torch.cat([(torch.zeros_like(p) if g is None else g).reshape(-1)
                          for g, p in zip(grads, self.params, strict=True)])  # fmt: skip
        return flat + self.damping * v

    def quadratics(self, v: Tensor) -> dict[str, Tensor]:
        """``v^T (F_k + damping I) v`` for each KL term ``k`` (``F = sum_k F_k``), from one
        ``J v``."""
        if self._term_grads is None:
            self._term_grads = {
                name: torch.autograd.grad(kl, self._leaves, create_graph=True, allow_unused=True)
                for name, kl in self._terms.items()
            }
        jv, vv = self.jvp(v), v @ v
        out = {}
        for name, grads in self._term_grads.items():
            hjv = self._hessian(grads, jv)
            out[name] = sum((a * b).sum() for a, b in zip(jv, hjv, strict=True)) + self.damping * vv
        return out


class CGResult(NamedTuple):
    """Outcome of :func:`conjugate_gradient`: the solution ``x`` and ``x^T A x``, from the
    iteration's own products (``A x = b - r``), so that the trust-region scale needs no product
    more."""

    x: Tensor
    quadratic: Tensor


def conjugate_gradient(
    fvp: Callable[[Tensor], Tensor], b: Tensor, iters: int = 10, residual_tol: float = 1e-10
) -> CGResult:
    """Approximately solves ``A x = b`` for a symmetric positive-definite ``A`` given only
    ``fvp(v) = A v`` (Hestenes and Stiefel 1952; TRPO appendix C), starting from ``x = 0``."""
    x = torch.zeros_like(b)
    r, p = b.clone(), b.clone()
    rr = r @ r
    for _ in range(iters):
        if rr <= residual_tol:
            break
        ap = fvp(p)
        alpha = rr / (p @ ap)
        x = x + alpha * p
        r = r - alpha * ap
        rr_new = r @ r
        p = r + (rr_new / rr) * p
        rr = rr_new
    return CGResult(x, x @ b - x @ r)


def natural_step(
    fvp: Callable[[Tensor], Tensor],
    g: Tensor,
    max_kl: float,
    cg_iters: int,
    quadratic: Callable[[Tensor], Tensor] | None = None,
) -> Tensor | None:
    """The trust-region step ``beta s`` of TRPO (Schulman et al. 2015, appendix C): ``s`` solves
    ``A s = g`` by conjugate gradient (``A = fvp``, the damped Fisher) and ``beta`` makes the
    quadratic KL ``1/2 beta^2 q(s)`` equal ``max_kl``; ``q(s)`` is ``s^T A s`` from CG's own
    products, or ``quadratic(s)`` (e.g. the largest per-head quadratic). None when the
    curvature is not positive and finite."""
    s, s_a_s = conjugate_gradient(fvp, g, cg_iters)
    q = 0.5 * (s_a_s if quadratic is None else quadratic(s))
    if not (q > 0 and q.isfinite()):
        return None
    return torch.sqrt(max_kl / q) * s


class LineSearchResult(NamedTuple):
    """Outcome of :func:`backtracking_line_search`: the accepted parameters (the start when not
    accepted), the objective there, the number of halvings tried and whether a step was taken."""

    params: Tensor
    objective: float
    backtracks: int
    accepted: bool


def backtracking_line_search(
    evaluate: Callable[[Tensor], tuple[float, bool]],
    x0: Tensor,
    full_step: Tensor,
    expected_improvement: float,
    *,
    f0: float,
    max_backtracks: int = 10,
    coeff: float = 0.8,
    accept_ratio: float = 0.1,
) -> LineSearchResult:
    """Tries ``x0 + coeff^k full_step`` for ``k = 0..max_backtracks-1`` and accepts the first with
    ``evaluate(x) = (f, feasible)``: ``feasible`` (the KL constraint), an actual improvement
    ``f - f0 > 0`` and an improvement at least ``accept_ratio`` of the linear prediction
    ``coeff^k expected_improvement`` (TRPO sec. 6 and appendix C; modular_rl's ``linesearch``).
    """
    for k in range(max_backtracks):
        fraction = coeff**k
        x = x0 + fraction * full_step
        f, feasible = evaluate(x)
        improvement = f - f0
        ratio = improvement / (fraction * expected_improvement)
        if feasible and improvement > 0 and ratio > accept_ratio:
            return LineSearchResult(x, f, k, True)
    return LineSearchResult(x0, f0, max_backtracks, False)


def explained_variance(prediction: Tensor, target: Tensor) -> Tensor:
    """``1 - Var[target - prediction] / Var[target]`` over all entries: 1 for a perfect critic, 0
    for one predicting the mean, negative when worse; NaN when the target is constant."""
    var = target.detach().var()
    return 1 - (target - prediction).detach().var() / var if var > 0 else var.new_tensor(torch.nan)


def _unflatten(flat: Tensor, like: Sequence[Tensor]) -> list[Tensor]:
    sizes = [p.numel() for p in like]
    return [chunk.view_as(p) for chunk, p in zip(flat.split(sizes), like, strict=True)]
