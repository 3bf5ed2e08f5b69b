"""Losses of the learning agents: TRPO and its pure building blocks (SPEC 4)."""

from uav_torchrl.objectives.critic import fit_critic
from uav_torchrl.objectives.functional import (
    CGResult,
    GaussNewtonFisher,
    HessianFisher,
    LineSearchResult,
    backtracking_line_search,
    conjugate_gradient,
    explained_variance,
    fisher_vector_product,
    flat_grad,
    get_flat_params,
    natural_step,
    set_flat_params,
)
from uav_torchrl.objectives.heads import head_entropies, head_kls, head_log_probs, policy_heads
from uav_torchrl.objectives.trpo import TRPOLoss

__all__ = [
    "CGResult",
    "GaussNewtonFisher",
    "HessianFisher",
    "LineSearchResult",
    "TRPOLoss",
    "backtracking_line_search",
    "conjugate_gradient",
    "explained_variance",
    "fisher_vector_product",
    "fit_critic",
    "flat_grad",
    "get_flat_params",
    "head_entropies",
    "head_kls",
    "head_log_probs",
    "natural_step",
    "policy_heads",
    "set_flat_params",
]
