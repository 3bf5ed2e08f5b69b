"""Meta-learning (MLCADRL, paper IV-B.2): MAML around CADRL's actor with per-task TensorDict
parameters, vectorised over tasks; the outer TRPO step; the meta-test adaptation protocol."""

from uav_torchrl.meta.maml import MAML, Adaptation, Batch
from uav_torchrl.meta.policy import TaskActor, TaskPolicy
from uav_torchrl.meta.trpo import MetaTRPO

__all__ = ["MAML", "Adaptation", "Batch", "MetaTRPO", "TaskActor", "TaskPolicy"]
