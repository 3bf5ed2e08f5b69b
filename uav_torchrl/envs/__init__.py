"""The UAV data-collection environment: config, physics, tasks, the batched TorchRL env and its
gymnasium counterpart."""

from uav_torchrl.envs.config import UAVEnvConfig
from uav_torchrl.envs.tasks import Task, TaskSampler, default_task, make_task
from uav_torchrl.envs.uav_env import UAVDataCollectionEnv, make_uav_env

__all__ = [
    "Task",
    "TaskSampler",
    "UAVDataCollectionEnv",
    "UAVEnvConfig",
    "default_task",
    "make_task",
    "make_uav_env",
]
