"""Pure functions of the TRPO update (Schulman et al. 2015, "Trust Region Policy Optimization",
appendix C): flat parameters and gradients, the exact Fisher-vector product, conjugate gradient,
the backtracking line search, and the critic's explained variance."""

from __future__ import annotations

from collections.abc import Callable, Sequence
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


def conjugate_gradient(
    fvp: Callable[[Tensor], Tensor], b: Tensor, iters: int = 10, residual_tol: float = 1e-10
) -> Tensor:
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
    return x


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
