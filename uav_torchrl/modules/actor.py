"""The spec-driven stochastic actor of CADRL (SPEC 4, paper IV-B.1).

:func:`make_actor` walks an action spec: a float ``Bounded`` leaf gets a diagonal-Gaussian head
(``TanhNormal`` squashed into the bounds, or ``IndependentNormal`` whose samples the env clips), a
``Categorical``/``OneHot`` leaf a categorical head, masked for the ``"schedule"`` leaf when the env
publishes ``mask_key``. All heads share one trunk. The distribution is always a
``CompositeDistribution``, a single-leaf spec included, so a loss sees one interface: ``dist.dists``
maps each head's key to its distribution, and each action leaf has its own log-prob key
``<leaf>_log_prob``; their **sum** is the log-probability of the whole action.

``discrete_head="joint"`` is the paper's single softmax over the ``A_d = 2(N+1)`` (schedule,
offload) pairs: one :class:`JointCategorical` over the product of the categorical leaves, in a
:class:`JointCompositeDistribution` that writes its samples as the separate leaves the env reads.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Literal

import torch
import torch.distributions as D
from tensordict import NestedKey, TensorDictBase, unravel_key
from tensordict.nn import (
    CompositeDistribution,
    InteractionType,
    ProbabilisticTensorDictModule,
    ProbabilisticTensorDictSequential,
    TensorDictModule,
    TensorDictSequential,
    composite_lp_aggregate,
)
from torch import Tensor, nn
from torchrl.data import Bounded, Categorical, Composite, OneHot, TensorSpec
from torchrl.modules import ProbabilisticActor
from torchrl.modules.distributions import (
    IndependentNormal,
    MaskedCategorical,
    MaskedOneHotCategorical,
    OneHotCategorical,
    TanhNormal,
)

from uav_torchrl.errors import ConfigError, check_choice, check_widths
from uav_torchrl.modules.networks import (
    ACTIVATIONS,
    CategoricalHead,
    ContinuousHead,
    Head,
    PolicyNetwork,
    ProductMask,
    ScaleType,
    TensorModule,
)

ContinuousType = Literal["tanh_normal", "normal"]
DiscreteType = Literal["factorized", "joint"]
JOINT_HEAD = "discrete"  # the joint head's name: the paper's discrete actor
MASKED_LEAF = "schedule"


class JointCategorical(D.Distribution):
    """One categorical over the product of discrete leaves of ``sizes`` (paper IV-B.1: a single
    softmax over the 2(N+1) (schedule, offload) pairs).

    A value is the leaves' indices stacked, ``[*B, len(sizes)]``; the flat index is row-major
    (``k = schedule * 2 + offload``). ``mask`` (bool ``[*B, prod(sizes)]``) gives excluded pairs a
    log-probability of ``finfo.min`` instead of ``-inf``, so their probability is exactly zero and
    KL and its second derivatives stay finite.
    """

    arg_constraints: dict = {}  # noqa: RUF012 - torch's class attribute

    def __init__(self, logits: Tensor, sizes: Sequence[int], mask: Tensor | None = None) -> None:
        self.sizes = tuple(int(n) for n in sizes)
        if logits.shape[-1] != math.prod(self.sizes):
            raise ValueError(f"logits have {logits.shape[-1]} entries, sizes {self.sizes}")
        if mask is not None:
            logits = logits.masked_fill(~mask, torch.finfo(logits.dtype).min)
        self.flat = D.Categorical(logits=logits, validate_args=False)
        event = torch.Size([len(self.sizes)])
        super().__init__(self.flat.batch_shape, event, validate_args=False)

    def ravel(self, value: Tensor, sizes: Sequence[int] | None = None) -> Tensor:
        """Flat row-major index of ``value`` ``[..., len(sizes)]``."""
        index = torch.zeros_like(value[..., 0])
        for i, n in enumerate(self.sizes if sizes is None else sizes):
            index = index * n + value[..., i]
        return index

    def unravel(self, index: Tensor) -> Tensor:
        """The leaves' indices ``[..., len(sizes)]`` of a flat index."""
        return torch.stack(torch.unravel_index(index, self.sizes), dim=-1)

    def sample(self, sample_shape: torch.Size | Sequence[int] = ()) -> Tensor:
        return self.unravel(self.flat.sample(torch.Size(sample_shape)))

    def log_prob(self, value: Tensor) -> Tensor:
        return self.flat.log_prob(self.ravel(value))

    def entropy(self) -> Tensor:
        return self.flat.entropy()

    @property
    def mode(self) -> Tensor:
        return self.unravel(self.flat.mode)

    @property
    def deterministic_sample(self) -> Tensor:
        return self.mode

    def chain_log_prob(self, value: Tensor) -> Tensor:
        """``[..., len(sizes)]``: ``log p(x_1), log p(x_2 | x_1), ...`` (chain rule); the entries
        sum to :meth:`log_prob`."""
        k = len(self.sizes)
        table = self.flat.logits.unflatten(-1, self.sizes)
        prefixes = []
        for i in range(k, 0, -1):  # log p(x_1..x_i), marginalising the last k - i leaves
            index = self.ravel(value[..., :i], self.sizes[:i]).unsqueeze(-1)
            prefixes.append(torch.take_along_dim(table.flatten(-i), index, dim=-1).squeeze(-1))
            table = table.logsumexp(-1)
        cumulative = torch.stack(prefixes[::-1], dim=-1)
        return torch.diff(cumulative, dim=-1, prepend=torch.zeros_like(cumulative[..., :1]))


@D.register_kl(JointCategorical, JointCategorical)
def _kl_joint_categorical(p: JointCategorical, q: JointCategorical) -> Tensor:
    return D.kl_divergence(p.flat, q.flat)


class JointCompositeDistribution(CompositeDistribution):
    """A ``CompositeDistribution`` in which a :class:`JointCategorical` component stands for
    several action leaves.

    ``joint_leaves`` maps the component's key (never written to a tensordict) to its leaf keys.
    Samples, modes and deterministic samples are split into the leaves; the log-probability is split
    by the chain rule, ``log p(x_1) + log p(x_2 | x_1)``, into one ``<leaf>_log_prob`` entry per
    leaf, so the keys are those of a factorized actor and their sum is the joint log-probability.

    Sample it with tensordict's ``ProbabilisticTensorDictModule``: torchrl's
    ``SafeProbabilisticModule`` samples and scores composite components one by one and would skip
    the split.
    """

    def __init__(
        self,
        params: TensorDictBase,
        distribution_map: dict,
        *,
        joint_leaves: Mapping[NestedKey, Sequence[NestedKey]],
        name_map: dict | None = None,
        extra_kwargs: dict | None = None,
        log_prob_key: NestedKey | None = None,
        entropy_key: NestedKey | None = None,
    ) -> None:
        super().__init__(
            params,
            distribution_map,
            name_map=name_map,
            extra_kwargs=extra_kwargs,
            log_prob_key=log_prob_key,
            entropy_key=entropy_key,
        )
        self.joint_leaves = {unravel_key(k): list(v) for k, v in joint_leaves.items()}

    def _split(self, sample: TensorDictBase) -> TensorDictBase:
        for key, leaves in self.joint_leaves.items():
            for leaf, value in zip(leaves, sample.pop(key).unbind(-1), strict=True):
                sample.set(leaf, value)
        return sample

    def sample(self, shape: torch.Size | None = None) -> TensorDictBase:
        return self._split(super().sample(shape))

    @property
    def mode(self) -> TensorDictBase:
        return self._split(super().mode)

    @property
    def deterministic_sample(self) -> TensorDictBase:
        return self._split(super().deterministic_sample)

    def log_prob(self, sample: TensorDictBase) -> Tensor | TensorDictBase:
        if not composite_lp_aggregate():
            return self.log_prob_composite(sample)
        return self.log_prob_composite(sample, include_sum=True).get(self.log_prob_key)

    def log_prob_composite(
        self, sample: TensorDictBase, *, include_sum: bool | None = None
    ) -> TensorDictBase:
        out: dict[NestedKey, Tensor] = {}
        for key, dist in self.dists.items():
            if key not in self.joint_leaves:
                out[log_prob_key(key)] = dist.log_prob(sample.get(key))
                continue
            leaves = self.joint_leaves[key]
            chain = dist.chain_log_prob(torch.stack([sample.get(k) for k in leaves], dim=-1))
            out.update(zip(map(log_prob_key, leaves), chain.unbind(-1), strict=True))
        if composite_lp_aggregate() if include_sum is None else include_sum:
            total = sum(lp.reshape(*sample.shape, -1).sum(-1) for lp in out.values())
            out[self.log_prob_key] = total
        return sample.empty(recurse=True).update(out).filter_empty_()


def log_prob_key(key: NestedKey) -> NestedKey:
    """The log-prob key of an action leaf: ``("action", "move") -> ("action", "move_log_prob")``."""
    key = unravel_key(key)
    if isinstance(key, str):
        return f"{key}_log_prob"
    return (*key[:-1], f"{key[-1]}_log_prob")


def action_leaves(
    action_spec: TensorSpec, from_root: bool = False
) -> tuple[list[tuple[NestedKey, TensorSpec]], int]:
    """The ``(key, spec)`` of each action leaf, keyed from the tensordict root, and the number of
    batch dims of the spec.

    A ``Composite`` with an ``"action"`` entry (``env.full_action_spec``), or any ``Composite``
    with ``from_root`` (an env's full action spec whose leaves sit at the root, e.g. a gymnasium
    ``Dict`` space), is keyed as it is; any other spec (``env.action_spec``: a leaf, or the
    composite found under ``"action"``) is put under ``"action"``. A spec that is not a
    ``Composite`` must be unbatched.
    """
    if not isinstance(action_spec, Composite):
        return [("action", action_spec)], 0
    keyed = from_root or "action" in action_spec.keys()  # noqa: SIM118 - a spec
    prefix = () if keyed else ("action",)
    leaves = [
        (unravel_key((*prefix, *_as_tuple(key))), action_spec[key])
        for key in action_spec.keys(include_nested=True, leaves_only=True)
    ]
    return leaves, action_spec.ndim


class _Plan:
    """What :func:`make_actor` builds, head by head: network heads, distribution classes and
    their keys, mask modules."""

    def __init__(self, n_batch: int, mask_key: NestedKey | None, device: torch.device | None):
        self.n_batch, self.mask_key, self.device = n_batch, mask_key, device
        self.heads: list[Head] = []
        self.distribution_map: dict[str, type[D.Distribution]] = {}
        self.name_map: dict[str, NestedKey] = {}
        self.extra_kwargs: dict[str, dict] = {}
        self.joint_leaves: dict[NestedKey, list[NestedKey]] = {}
        self.masks: list[TensorDictModule] = []

    def _add(self, head: Head, key: NestedKey, dist: type[D.Distribution], **extra) -> None:
        self.heads.append(head)
        self.distribution_map[head.name] = dist
        self.name_map[head.name] = key
        if extra:
            self.extra_kwargs[head.name] = extra

    def _mask(self, name: str, sizes: Sequence[int], index: int) -> None:
        module = ProductMask(sizes, index)
        self.masks.append(TensorModule(module, [self.mask_key], [("params", name, "mask")]))

    def distribution_kwargs(self) -> dict:
        kwargs = {"distribution_map": self.distribution_map, "name_map": self.name_map}
        kwargs["extra_kwargs"] = self.extra_kwargs
        if self.joint_leaves:
            kwargs["joint_leaves"] = self.joint_leaves
        return kwargs

    def continuous(self, key: NestedKey, spec: Bounded, kind: ContinuousType) -> None:
        event = spec.shape[self.n_batch :]
        if len(event) != 1:
            raise ValueError(f"{key}: a continuous leaf must have one dim, got shape {event}")
        first = (0,) * self.n_batch
        low = spec.space.low[first].to(self.device)
        high = spec.space.high[first].to(self.device)
        name = _leaf_name(key)
        if kind == "tanh_normal":
            self._add(ContinuousHead(name, event[0]), key, TanhNormal, low=low, high=high)
        else:  # Gaussian in the box's units, centred in it; the env clips the samples
            self._add(ContinuousHead(name, event[0], low, high), key, IndependentNormal)

    def categorical(self, key: NestedKey, spec: Categorical | OneHot) -> None:
        name, n = _leaf_name(key), spec.space.n
        masked = name == MASKED_LEAF and self.mask_key is not None
        if isinstance(spec, OneHot):
            dist = MaskedOneHotCategorical if masked else OneHotCategorical
        else:
            dist = MaskedCategorical if masked else D.Categorical
        self._add(CategoricalHead(name, n), key, dist)
        if masked:
            self._mask(name, (n,), 0)

    def joint(self, leaves: Sequence[tuple[NestedKey, Categorical]]) -> None:
        keys = [key for key, _ in leaves]
        if any(isinstance(spec, OneHot) for _, spec in leaves):
            raise TypeError(f"discrete_head='joint' needs Categorical leaves, got OneHot in {keys}")
        sizes = [spec.space.n for _, spec in leaves]
        key = unravel_key((*_as_tuple(keys[0])[:-1], JOINT_HEAD))
        self._add(CategoricalHead(JOINT_HEAD, math.prod(sizes)), key, JointCategorical, sizes=sizes)
        self.joint_leaves[key] = keys
        names = [_leaf_name(k) for k in keys]
        if MASKED_LEAF in names and self.mask_key is not None:
            self._mask(JOINT_HEAD, sizes, names.index(MASKED_LEAF))


def make_actor(
    action_spec: TensorSpec,
    observation_dim: int,
    *,
    trunk_cells: Sequence[int] = (256, 256, 256),
    activation: str = "relu",
    continuous: ContinuousType = "tanh_normal",
    discrete_head: DiscreteType = "factorized",
    mask_key: NestedKey | None = "schedule_mask",
    scale: ScaleType = "param",
    init_scale: float = 1.0,
    schedule_scorer: nn.Module | None = None,
    encoder: nn.Module | None = None,
    trunk: Callable[..., nn.Module] | None = None,
    heads: Mapping[str, Callable[..., nn.Module]] | None = None,
    from_root: bool = False,
    device: torch.device | str | None = None,
) -> ProbabilisticTensorDictSequential:
    """The CADRL actor: a shared trunk (paper: 3 x 256 ReLU) and one head per action leaf.

    Args:
        action_spec: ``env.full_action_spec`` or ``env.action_spec`` (see :func:`action_leaves`);
            float ``Bounded`` leaves of one dim, ``Categorical`` (scalar) and ``OneHot`` leaves.
        observation_dim: size of ``"observation"`` ``[*B, observation_dim]``.
        trunk_cells, activation: the shared trunk.
        continuous: ``"tanh_normal"`` (squashed into the bounds) or ``"normal"`` (loc and scale
            in the box's units; samples outside the box are clipped by the env).
        discrete_head: ``"factorized"`` (one categorical per leaf) or ``"joint"`` (one
            :class:`JointCategorical` over the product of the categorical leaves; with fewer than
            two such leaves it is the factorized head).
        mask_key: bool key of the allowed ``"schedule"`` values ``[*B, n]``, an input of the
            actor; ``None`` for no mask.
        scale: ``"param"`` (state-independent log-std, TRPO's choice) or ``"state"``.
        init_scale: initial std (pre-tanh for ``tanh_normal``, half-widths for ``normal``).
        schedule_scorer: optional ``observation [*B, obs_dim] -> [*B, n - 1]`` added to the
            ``"schedule"`` head's logits of the values ``1..n-1`` (e.g.
            :class:`~uav_torchrl.modules.SensorScorer`); factorized discrete heads only.
        encoder: optional ``(observation, mask) -> [*B, encoder.out_features]`` fed to the
            trunk beside the observation (e.g. :class:`~uav_torchrl.modules.SensorAttention`);
            it reads ``mask_key``.
        trunk: the shared trunk's factory, called ``trunk(in_features=...)`` (the observation
            size, plus the encoder's width), returning a module ``[*B, in_features] ->
            [*B, width]`` (``width`` is its ``out_features`` or read from one forward pass); None:
            an MLP of ``trunk_cells`` and ``activation``
            (:func:`~uav_torchrl.modules.networks.make_trunk`).
        heads: output-layer factories by kind: ``"continuous"`` is called ``(in_features=width,
            head=ContinuousHead)`` and returns a module ``features -> (loc, scale)`` each
            ``[*B, head.size]`` (``tanh_normal``: pre-squash; ``normal``: in the box's units,
            ``head.low``/``head.high`` set); ``"categorical"`` is called ``(in_features=width,
            head=CategoricalHead)`` and returns ``features -> logits [*B, head.size]``. A missing
            kind: :class:`~uav_torchrl.modules.networks.GaussianParams` of ``scale`` and
            ``init_scale``, :func:`~uav_torchrl.modules.networks.make_logits`.
        from_root: ``action_spec`` is an env's ``full_action_spec``, keyed from the root
            (:func:`action_leaves`).
        device: where parameters and the bounds live (the bounds are distribution arguments,
            not buffers: build the actor on its device rather than moving it).

    Returns:
        A torchrl ``ProbabilisticActor`` reading ``"observation"`` (and ``mask_key``), writing the
        action leaves, ``("params", head, ...)`` and one ``<leaf>_log_prob`` per leaf; it samples
        by default and returns modes under ``ExplorationType.DETERMINISTIC``. With the joint head
        it is a ``ProbabilisticTensorDictSequential`` (``ProbabilisticActor``'s base class) whose
        sampler is tensordict's ``ProbabilisticTensorDictModule``: torchrl's module samples and
        scores the components one by one, which would bypass the split into leaves.
    """
    check_choice("continuous", continuous, ("tanh_normal", "normal"))
    check_choice("discrete_head", discrete_head, ("factorized", "joint"))
    trunk_cells = check_widths("trunk_cells", trunk_cells)
    check_choice("activation", activation, sorted(ACTIVATIONS))
    heads = dict(heads or {})
    unknown = set(heads) - {"continuous", "categorical"}
    if unknown:
        raise ConfigError("heads", sorted(unknown), "continuous, categorical", "unknown kinds")
    leaves, n_batch = action_leaves(action_spec, from_root)
    plan = _Plan(n_batch, mask_key, torch.device(device) if device is not None else None)
    discrete = []
    for key, spec in leaves:
        if isinstance(spec, Bounded) and spec.dtype.is_floating_point:
            plan.continuous(key, spec, continuous)
        elif isinstance(spec, Categorical | OneHot) and spec.shape[n_batch:] == _event(spec):
            discrete.append((key, spec))
        else:
            raise TypeError(f"{key}: unsupported action spec {type(spec).__name__}{spec.shape}")
    scorers = {} if schedule_scorer is None else {"schedule": schedule_scorer}
    if scorers and (discrete_head == "joint" or "schedule" not in map(_leaf_name, dict(discrete))):
        raise ValueError("schedule_scorer needs a 'schedule' leaf and discrete_head='factorized'")
    if discrete_head == "joint" and len(discrete) > 1:
        plan.joint(discrete)
    else:
        for key, spec in discrete:
            plan.categorical(key, spec)
    net = PolicyNetwork(
        observation_dim, plan.heads, trunk_cells=trunk_cells, activation=activation, scale=scale,
        init_scale=init_scale, scorers=scorers, encoder=encoder, trunk=trunk,
        continuous_head=heads.get("continuous"), categorical_head=heads.get("categorical"),
    )  # fmt: skip
    if encoder is not None and mask_key is None:
        raise ValueError("an actor encoder reads the schedule mask: it needs mask_key")
    in_keys = ["observation"] if encoder is None else ["observation", mask_key]
    params = TensorDictSequential(
        TensorModule(net, in_keys=in_keys, out_keys=net.out_keys()), *plan.masks
    )
    kwargs = {
        "in_keys": ["params"],
        "out_keys": [key for key, _ in leaves],
        "distribution_kwargs": plan.distribution_kwargs(),
        "return_log_prob": True,
        "default_interaction_type": InteractionType.RANDOM,
    }
    if plan.joint_leaves:  # torchrl's fused sample-and-score would bypass the split of the leaves
        sampler = ProbabilisticTensorDictModule(
            distribution_class=JointCompositeDistribution, **kwargs
        )
        actor = ProbabilisticTensorDictSequential(params, sampler)
    else:
        actor = ProbabilisticActor(params, distribution_class=CompositeDistribution, **kwargs)
    return actor.to(device) if device is not None else actor


def _event(spec: Categorical | OneHot) -> torch.Size:
    return torch.Size([spec.space.n]) if isinstance(spec, OneHot) else torch.Size([])


def _leaf_name(key: NestedKey) -> str:
    return _as_tuple(key)[-1]


def _as_tuple(key: NestedKey) -> tuple[str, ...]:
    key = unravel_key(key)
    return (key,) if isinstance(key, str) else key
