"""Where TorchRL 0.14.1's losses fail on a composite (hybrid) action, and one failure on any
action (5), worked around in this one place (docs/torchrl_compat.md has the minimal
reproductions, the upstream search, and ``tests/unit/test_compat.py`` fails once a
reproduction stops failing, i.e. when a workaround here is no longer needed):

1. ``A2CLoss.in_keys`` puts ``tensor_keys.action`` in a ``set``; with a composite action that is
   a list of leaves (``TypeError: unhashable type: 'list'``, on every call, through
   ``@dispatch``). :func:`with_workarounds` gives such a loss ``in_keys`` that list the
   leaves.
2. ``A2CLoss.get_entropy_bonus`` samples the whole composite with ``rsample`` when it has no
   closed-form entropy (a ``TanhNormal`` head), which a categorical head cannot
   (``NotImplementedError``). The loss gets TorchRL's own per-head ``composite_entropy`` (PPO's),
   summed over the heads.
3. ``KLPENPPOLoss`` estimates ``KL(old || new)`` by Monte Carlo when no KL is registered for the
   pair, and no KL is registered for ``CompositeDistribution``; the estimate then fails on a
   ``MaskedCategorical`` head (``log_prob`` of a sample with a sample dimension: ``ValueError:
   Expected input batch_size (B) to match target batch_size (1)``). Importing this module
   registers the composite's analytic KL, the sum of its heads' KLs (:func:`head_kls`; the heads
   are independent given the state), so that every ``kl_divergence`` of two composites has it.
4. ``PPOLoss`` (``ClipPPOLoss``, ``KLPENPPOLoss``) on a composite with one head (a gymnasium
   task's single action leaf, through the spec-driven actor): its constructor sets
   ``sample_log_prob`` to the one key, so that the stored log-prob is a tensor, and its forward
   then warns on every call that a composite's log-prob should be a tensordict (an error under
   ``-W error``, as in the tests). The loss gets that key as a list of one.
5. ``KLPENPPOLoss`` adapts its penalty ``beta`` in every ``forward`` (every minibatch) from that
   minibatch's KL, without a floor. PPO's first minibatches of each epoch sit at the
   collection's parameters (KL about 0), so ``beta`` halves on each of them, underflows to
   exactly 0 in float32 within a few iterations, and can never grow again (0 * 2 = 0): the
   penalty is gone and the unclipped surrogate diverges. The loss gets a ``forward`` that leaves
   ``beta`` as it found it (and reports it as ``beta``) and ``update_adaptive_parameters``, which
   the update rule calls once an iteration with the mean outputs of its last epoch: Schulman et
   al.'s (2017, sec. 4) once-a-policy-update rule on the mean KL, as pytorch/rl#1922 advises.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
import torch.distributions as D
from tensordict import NestedKey, TensorDictBase, is_tensor_collection
from tensordict.nn import CompositeDistribution, set_composite_lp_aggregate
from torch import Tensor, nn
from torchrl.modules.distributions.utils import composite_entropy
from torchrl.objectives import A2CLoss, KLPENPPOLoss, LossModule, PPOLoss

from uav_torchrl.objectives.heads import head_kls

_ACTION = "__composite_action__"  # a hashable stand-in for the list of action leaves
_FIXED: dict[type, type] = {}  # a loss class -> its subclass with the workarounds


@D.register_kl(CompositeDistribution, CompositeDistribution)
def _composite_kl(p: CompositeDistribution, q: CompositeDistribution) -> Tensor:
    """``KL(p || q)`` ``[*B]`` of two composites over the same heads: the sum of the heads'."""
    return sum(head_kls(p, q).values())


def with_workarounds(loss: LossModule) -> LossModule:
    """``loss`` itself with the workarounds (see the module) that apply to it: its class
    swapped for a subclass with ``in_keys`` that list the action leaves (1), for an
    ``A2CLoss`` a composite's entropy bonus (2), for a ``KLPENPPOLoss`` its ``beta`` adapted once
    an iteration (5); a one-head composite's log-prob key as a list for a ``PPOLoss`` (4).
    Other losses are returned as they are."""
    keys = getattr(loss, "tensor_keys", None)
    if isinstance(loss, PPOLoss) and _composite(loss) and isinstance(keys.sample_log_prob,
                                                                     NestedKey):  # fmt: skip
        loss.set_keys(sample_log_prob=[keys.sample_log_prob])
    cls = type(loss)
    if cls in _FIXED.values():
        return loss
    try:
        loss.in_keys  # noqa: B018 (the property is what fails)
        lists_keys = False
    except TypeError as err:
        if "unhashable" not in str(err):
            raise
        lists_keys = True
    except AttributeError:  # a loss of one's own need not have in_keys
        lists_keys = False
    if not lists_keys and not isinstance(loss, A2CLoss | KLPENPPOLoss):
        return loss
    if cls not in _FIXED:
        members = {"get_entropy_bonus": _entropy_bonus} if isinstance(loss, A2CLoss) else {}
        if isinstance(loss, KLPENPPOLoss):
            members |= {"forward": _forward_at_beta, "update_adaptive_parameters": _adapt_beta}
        if lists_keys:
            members["in_keys"] = property(_leaves_in_keys(cls.in_keys.fget))
        _FIXED[cls] = type(cls.__name__, (cls,), {"__module__": cls.__module__, **members})
    loss.__class__ = _FIXED[cls]
    return loss


def _composite(loss: LossModule) -> bool:
    """Whether the loss's actor samples from a ``CompositeDistribution``."""
    actor = getattr(loss, "actor_network", None)
    modules = getattr(actor, "module", None)
    last = modules[-1] if isinstance(modules, nn.ModuleList) else actor
    kind = getattr(last, "distribution_class", None)
    return isinstance(kind, type) and issubclass(kind, CompositeDistribution)


def _leaves_in_keys(in_keys):
    """The class's ``in_keys`` computed with a hashable stand-in for a list of action leaves,
    the stand-in then replaced by the leaves."""

    def fixed(self) -> list[NestedKey]:
        keys = self.tensor_keys
        leaves = keys.action
        if not isinstance(leaves, list):
            return in_keys(self)
        keys.action = _ACTION  # the dataclass field itself: set_keys would rebuild estimators
        try:
            found = in_keys(self)
        finally:
            keys.action = leaves
        out: list[NestedKey] = []
        for key in found:
            out += leaves if key == _ACTION else [key]
        return out

    return fixed


def _entropy_bonus(self: A2CLoss, dist: D.Distribution) -> Tensor:
    """A2C's entropy bonus ``[*B, 1]``; of a composite, the sum of its heads' entropies
    (closed forms where they exist, reparameterised samples otherwise)."""
    if not isinstance(dist, CompositeDistribution):
        return A2CLoss.get_entropy_bonus(self, dist)
    with set_composite_lp_aggregate(False):
        entropy = composite_entropy(dist, self.samples_mc_entropy)
    if is_tensor_collection(entropy):
        entropy = _summed(entropy)
    return entropy.unsqueeze(-1)


def _forward_at_beta(self: KLPENPPOLoss, tensordict: TensorDictBase) -> TensorDictBase:
    """The loss's own forward at the current ``beta``, which it then leaves as it was; the
    ``beta`` used is an output (logged as ``loss/beta``)."""
    beta = self.beta.detach().clone()
    out = super(type(self), self).forward(tensordict)
    self.beta.data.copy_(beta)
    out.set("beta", beta)
    return out


def _adapt_beta(self: KLPENPPOLoss, last_epoch: Mapping[str, float]) -> None:
    """Schulman et al.'s rule once an iteration, from ``d``, the mean ``kl`` of the last
    epoch's minibatches: ``beta *= increment`` if ``d > 1.5 dtarg``, ``beta *= decrement`` if
    ``d < dtarg / 1.5``."""
    kl = last_epoch["kl"]
    if kl > self.dtarg * 1.5:
        self.beta.data *= self.increment
    elif kl < self.dtarg / 1.5:
        self.beta.data *= self.decrement


def _summed(entropies: TensorDictBase) -> Tensor:
    """The heads' entropies summed to ``[*B]`` (a head's own event dims reduced first)."""
    batch = entropies.batch_size
    leaves = entropies.values(include_nested=True, leaves_only=True)
    return torch.stack([v.reshape(*batch, -1).sum(-1) for v in leaves]).sum(0)
