"""Networks of the actor and critic: MLPs and the multi-head policy network (SPEC 4, paper IV-B.1:
a shared trunk then one output layer per action component).

Every layer has an explicit ``in_features`` (no lazy layers), so the parameters exist at
construction and work with functional calls, ``vmap`` and flat-parameter updates (TRPO).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Literal

import torch
from tensordict import NestedKey
from tensordict.nn import InteractionType, TensorDictModule
from tensordict.nn.probabilistic import interaction_type
from torch import Tensor, nn
from torch.nn import functional as F
from torchrl.modules import MLP

from uav_torchrl.errors import check_choice, check_number, check_widths

ACTIVATIONS: dict[str, type[nn.Module]] = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU}

ScaleType = Literal["param", "state"]

# Output layers start near zero, so the first policy is close to uniform over the discrete choices
# and centred in the continuous box (Andrychowicz et al. 2021, "What matters in on-policy RL").
_HEAD_GAIN = 0.01
_MIN_SCALE = 1e-4


def sampling() -> bool:
    """Whether a stochastic module should sample now: under no interaction type or
    ``RANDOM`` (training, collection); ``DETERMINISTIC``, ``MODE`` or ``MEAN`` (evaluation) ask
    for its deterministic action."""
    return interaction_type() in (None, InteractionType.RANDOM)


def activation_class(name: str) -> type[nn.Module]:
    """The ``nn.Module`` class of an activation name (``"relu"``, ``"tanh"``, ``"elu"``)."""
    check_choice("activation", name, sorted(ACTIVATIONS))
    return ACTIVATIONS[name]


def make_mlp(
    in_features: int,
    cells: Sequence[int],
    *,
    out_features: int | None = None,
    activation: str = "relu",
    device: torch.device | str | None = None,
) -> MLP:
    """An MLP ``in_features -> cells -> out_features``; with ``out_features=None`` its output is
    the last hidden layer, activated (a trunk)."""
    cells = check_widths("cells", cells)
    last = out_features is None
    return MLP(
        in_features=in_features,
        out_features=cells[-1] if last else out_features,
        num_cells=cells[:-1] if last else cells,
        activation_class=activation_class(activation),
        activate_last_layer=last,
        device=device,
    )


def make_trunk(
    in_features: int, cells: Sequence[int] = (256, 256, 256), activation: str = "relu"
) -> MLP:
    """The actor's default shared trunk (``agent.actor.trunk``): an MLP of ``cells`` widths,
    its last layer activated; ``[*B, in_features] -> [*B, cells[-1]]``."""
    return make_mlp(in_features, cells, activation=activation)


def feature_width(module: nn.Module, in_features: int) -> int:
    """The output width of a trunk: its ``out_features`` attribute, else that of a forward pass
    of two zero rows in eval mode, outside the global RNG stream (a user's trunk need not say
    its width; batch norm and dropout trunks are probed as they will be evaluated)."""
    width = getattr(module, "out_features", None)
    if isinstance(width, int):
        return width
    param = next(iter(module.parameters()), None)
    probe = torch.zeros(2, in_features, device=None if param is None else param.device)
    training = module.training
    try:
        with torch.no_grad(), torch.random.fork_rng(devices=[]):
            out = module.eval()(probe)
    finally:
        module.train(training)
    if not isinstance(out, Tensor) or out.ndim != 2 or out.shape[0] != 2:
        raise ValueError(
            f"agent.actor.trunk must map [*B, {in_features}] to a tensor [*B, width]; on two rows "
            f"it returned {type(out).__name__}{tuple(getattr(out, 'shape', ()))}"
        )
    return int(out.shape[-1])


@dataclass(frozen=True)
class ContinuousHead:
    """A diagonal-Gaussian head of ``size`` dims. With ``low``/``high`` its outputs are mapped
    affinely onto the box (loc starts at the centre, scale is in units of the half-width)."""

    name: str
    size: int
    low: Tensor | None = None
    high: Tensor | None = None


@dataclass(frozen=True)
class CategoricalHead:
    """A categorical head: ``size`` logits."""

    name: str
    size: int


Head = ContinuousHead | CategoricalHead


class DirectWrite:
    """Mixin for ``TensorDictModule`` subclasses: tensor outputs are written as they are.

    tensordict 0.14.3 passes every output through ``TensorDict.from_any``, which looks up the
    optional ``pandas`` package with ``importlib`` on each call (about 0.2 ms per output tensor,
    more than the network itself at collection batch sizes); a module returning tensors needs no
    conversion. Anything else takes the base class's path.
    """

    def _write_to_tensordict(self, tensordict, tensors, tensordict_out=None, out_keys=None):
        if tensordict_out is not None or self.inplace is not True:
            return super()._write_to_tensordict(tensordict, tensors, tensordict_out, out_keys)
        keys = self.out_keys_source if out_keys is None else out_keys
        if len(keys) != len(tensors) or not all(isinstance(t, Tensor) for t in tensors):
            return super()._write_to_tensordict(tensordict, tensors, tensordict_out, out_keys)
        for key, tensor in zip(keys, tensors, strict=True):
            if key != "_":
                tensordict.set(key, tensor)
        return tensordict


class TensorModule(DirectWrite, TensorDictModule):
    """``TensorDictModule`` with :class:`DirectWrite`."""


class GaussianParams(nn.Module):
    """Loc and scale of a diagonal Gaussian.

    ``scale="param"``: a learned state-independent log-std vector, as in TRPO (Schulman et al.
    2015, sec. 8); ``"state"``: ``softplus(x + b) + 1e-4`` from the features, ``b`` chosen so the
    initial scale is ``init_scale`` (torchrl's biased softplus).
    """

    def __init__(self, in_features: int, head: ContinuousHead, scale: ScaleType = "param",
                 init_scale: float = 1.0) -> None:  # fmt: skip
        super().__init__()
        check_choice("scale", scale, ("param", "state"))
        check_number("init_scale", init_scale, 0.0, low_open=True, high_open=True)
        self.loc = small_linear(in_features, head.size)
        self.log_scale = self.scale = None
        if scale == "param":
            self.log_scale = nn.Parameter(torch.full((head.size,), math.log(init_scale)))
        else:
            self.scale = small_linear(in_features, head.size)
            self.scale_bias = math.log(math.expm1(init_scale))  # softplus(bias) = init_scale
        offset = torch.zeros(head.size) if head.low is None else (head.high + head.low) / 2
        gain = torch.ones(head.size) if head.low is None else (head.high - head.low) / 2
        self.register_buffer("offset", offset.float())
        self.register_buffer("gain", gain.float())

    def forward(self, features: Tensor) -> tuple[Tensor, Tensor]:
        loc = self.loc(features)
        if self.log_scale is not None:
            scale = self.log_scale.exp().expand_as(loc)
        else:
            scale = F.softplus(self.scale(features) + self.scale_bias) + _MIN_SCALE
        return self.offset + self.gain * loc, self.gain * scale


class PolicyNetwork(nn.Module):
    """Shared trunk, then one output layer per head (paper IV-B.1, theta^s then theta^d, theta^c).

    ``forward(observation [*B, obs_dim])`` (and the schedule mask with an ``encoder``, e.g.
    :class:`~uav_torchrl.modules.sensors.SensorAttention`) returns the heads' parameters flat,
    in the order of
    :meth:`out_keys`: ``("params", name, "loc"|"scale")`` ``[*B, size]`` for a continuous head,
    ``("params", name, "logits")`` ``[*B, size]`` for a categorical one.
    """

    def __init__(
        self,
        observation_dim: int,
        heads: Sequence[Head],
        *,
        trunk_cells: Sequence[int] = (256, 256, 256),
        activation: str = "relu",
        scale: ScaleType = "param",
        init_scale: float = 1.0,
        scorers: dict[str, nn.Module] | None = None,
        encoder: nn.Module | None = None,
        trunk: Callable[..., nn.Module] | None = None,
        continuous_head: Callable[..., nn.Module] | None = None,
        categorical_head: Callable[..., nn.Module] | None = None,
    ) -> None:
        super().__init__()
        # (observation, mask) -> [*B, encoder.out_features], fed to the trunk beside the observation
        self.encoder = encoder
        self.heads = list(heads)
        names = {h.name for h in self.heads if not isinstance(h, ContinuousHead)}
        if not set(scorers or {}) <= names:
            raise ValueError(f"scorers {sorted(scorers)} must name categorical heads of {names}")
        # observation -> [*B, size - 1] scores added to a categorical head's logits 1..size-1
        self.scorers = nn.ModuleDict(scorers or {})
        in_features = observation_dim + (0 if encoder is None else encoder.out_features)
        if trunk is None:
            self.trunk = make_trunk(in_features, trunk_cells, activation)
        else:
            self.trunk = trunk(in_features=in_features)
        width = feature_width(self.trunk, in_features)
        if continuous_head is None:
            continuous_head = partial(GaussianParams, scale=scale, init_scale=init_scale)
        categorical_head = categorical_head or make_logits
        self.outputs = nn.ModuleDict(
            {
                h.name: continuous_head(in_features=width, head=h)
                if isinstance(h, ContinuousHead)
                else categorical_head(in_features=width, head=h)
                for h in self.heads
            }
        )

    def out_keys(self) -> list[NestedKey]:
        """The tensordict keys of the outputs, in order."""
        keys: list[NestedKey] = []
        for h in self.heads:
            names = ("loc", "scale") if isinstance(h, ContinuousHead) else ("logits",)
            keys.extend(("params", h.name, n) for n in names)
        return keys

    def forward(self, observation: Tensor, mask: Tensor | None = None) -> tuple[Tensor, ...]:
        inputs = observation
        if self.encoder is not None:
            inputs = torch.cat([observation, self.encoder(observation, mask)], -1)
        features = self.trunk(inputs)
        out: list[Tensor] = []
        for h in self.heads:
            value = self.outputs[h.name](features)
            if h.name in self.scorers:
                scores = self.scorers[h.name](observation)
                value = value + torch.cat([torch.zeros_like(scores[..., :1]), scores], -1)
            out.extend(value if isinstance(value, tuple) else (value,))
        return tuple(out)


class ProductMask(nn.Module):
    """Mask of a product space from the mask of one factor: ``mask [*B, sizes[index]]`` ->
    ``[*B, prod(sizes)]`` (row-major), true where that factor's value is allowed. With one factor
    it is the identity."""

    def __init__(self, sizes: Sequence[int], index: int) -> None:
        super().__init__()
        self.sizes, self.index = tuple(sizes), index

    def forward(self, mask: Tensor) -> Tensor:
        shape = [1] * len(self.sizes)
        shape[self.index] = self.sizes[self.index]
        batch = mask.shape[:-1]
        return mask.reshape(*batch, *shape).expand(*batch, *self.sizes).flatten(-len(self.sizes))


def small_linear(in_features: int, out_features: int) -> nn.Linear:
    """A linear output layer with small weights and zero bias (a near-uniform initial policy)."""
    layer = nn.Linear(in_features, out_features)
    with torch.no_grad():
        layer.weight.mul_(_HEAD_GAIN)
        layer.bias.zero_()
    return layer


def make_logits(in_features: int, head: CategoricalHead) -> nn.Linear:
    """The default categorical head (``agent.actor.heads.categorical``): a linear layer of
    ``head.size`` logits with small weights (a near-uniform initial policy)."""
    return small_linear(in_features, head.size)
