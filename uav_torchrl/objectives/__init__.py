"""Losses of the learning agents: TRPO and its pure building blocks (SPEC 4)."""

from uav_torchrl.objectives.functional import (
    LineSearchResult,
    backtracking_line_search,
    conjugate_gradient,
    explained_variance,
    fisher_vector_product,
    flat_grad,
    get_flat_params,
    set_flat_params,
)
from uav_torchrl.objectives.trpo import (
    TRPOLoss,
    head_entropies,
    head_kls,
    policy_heads,
)

__all__ = [
    "LineSearchResult",
    "TRPOLoss",
    "backtracking_line_search",
    "conjugate_gradient",
    "explained_variance",
    "fisher_vector_product",
    "flat_grad",
    "get_flat_params",
    "head_entropies",
    "head_kls",
    "policy_heads",
    "set_flat_params",
]
