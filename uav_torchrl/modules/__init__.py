"""Actor and critic networks of the learning agents (SPEC 4)."""

from uav_torchrl.modules.actor import (
    JointCategorical,
    JointCompositeDistribution,
    action_leaves,
    log_prob_key,
    make_actor,
)
from uav_torchrl.modules.critic import as_critic, make_critic
from uav_torchrl.modules.networks import (
    GaussianParams,
    PolicyNetwork,
    make_logits,
    make_mlp,
    make_trunk,
)
from uav_torchrl.modules.sensors import SensorAttention, SensorMLP, SensorScorer

__all__ = [
    "GaussianParams",
    "JointCategorical",
    "JointCompositeDistribution",
    "PolicyNetwork",
    "SensorAttention",
    "SensorMLP",
    "SensorScorer",
    "action_leaves",
    "as_critic",
    "log_prob_key",
    "make_actor",
    "make_critic",
    "make_logits",
    "make_mlp",
    "make_trunk",
]
