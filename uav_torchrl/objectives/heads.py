"""The heads of a (composite) policy distribution: names, per-head KLs, entropies and
log-probs. The heads are independent given the state, so each total is the sum over heads."""

from __future__ import annotations

import torch
import torch.distributions as D
from tensordict import NestedKey, TensorDictBase
from tensordict.nn import CompositeDistribution
from torch import Tensor


def policy_heads(dist: D.Distribution) -> dict[str, D.Distribution]:
    """The heads of a policy by name: the components of a ``CompositeDistribution`` named by the
    last element of their key (``("action", "move") -> "move"``), or ``{"action": dist}``."""
    if not isinstance(dist, CompositeDistribution):
        return {"action": dist}
    return {(k if isinstance(k, str) else k[-1]): d for k, d in dist.dists.items()}


def head_groups(dist: D.Distribution) -> list[list[str]]:
    """The heads split into the paper's two actors: the continuous heads (reparameterisable,
    e.g. ``TanhNormal``), then the discrete ones (categoricals); an empty group is left out."""
    heads = policy_heads(dist)
    continuous = [name for name, d in heads.items() if d.has_rsample]
    discrete = [name for name in heads if name not in continuous]
    return [group for group in (continuous, discrete) if group]


def head_kls(old: D.Distribution, new: D.Distribution) -> dict[str, Tensor]:
    """Per-head analytic ``KL(old || new)`` ``[*B]``; their sum is the KL of the whole policy
    (the heads are independent given the state). No KL is registered for the composite."""
    new_heads = policy_heads(new)
    return {name: D.kl_divergence(d, new_heads[name]) for name, d in policy_heads(old).items()}


def head_entropies(dist: D.Distribution) -> dict[str, Tensor]:
    """Per-head entropy ``[*B]``. A ``TanhNormal`` has no closed form: it gets the entropy of its
    pre-squash Gaussian, deterministic and differentiable (the true one adds the expected
    log-Jacobian of the squashing)."""
    return {
        name: d.base_dist.entropy() if isinstance(d, D.TransformedDistribution) else d.entropy()
        for name, d in policy_heads(dist).items()
    }


def head_log_probs(dist: D.Distribution, tensordict: TensorDictBase,
                   action_key: NestedKey = "action") -> dict[str, Tensor]:  # fmt: skip
    """Per-head log-prob ``[*B]`` of the batch's action (a joint head scores its leaves
    together); the sum over the heads is the policy's log-prob."""
    if not isinstance(dist, CompositeDistribution):
        return {"action": dist.log_prob(tensordict.get(action_key))}
    joint = getattr(dist, "joint_leaves", {})
    out = {}
    for key, d in dist.dists.items():
        leaves = joint.get(key)
        value = (
            torch.stack([tensordict.get(k) for k in leaves], -1) if leaves else tensordict.get(key)
        )
        out[key if isinstance(key, str) else key[-1]] = (
            d.log_prob(value).reshape(*tensordict.shape, -1).sum(-1)
        )
    return out
