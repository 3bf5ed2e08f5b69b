"""Shared helpers: env builders and action tensordicts for scripted scenarios."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

from uav_torchrl.envs import UAVDataCollectionEnv, UAVEnvConfig
from uav_torchrl.envs import keys as K

CONF_DIR = Path(__file__).resolve().parents[1] / "uav_torchrl" / "conf"

# A channel that never fails: an SNR threshold of -100 dB and (for the DC link) ample power.
RELIABLE = {"snr_threshold_db": -100.0, "tx_power": 100.0}
ALWAYS_ARRIVE = {"sample_rate": 1000.0}


def make_env(batch: int = 1, seed: int = 0, **cfg) -> UAVDataCollectionEnv:
    return UAVDataCollectionEnv(UAVEnvConfig(**cfg), batch_size=[batch], seed=seed)


def action(env: UAVDataCollectionEnv, speed=0.0, turn=0.0, schedule=0, offload=0) -> TensorDict:
    """The same action for every env of the batch."""
    b = env.num_envs
    move = torch.tensor([float(speed), float(turn)]).expand(b, 2).clone()
    return TensorDict(
        {
            K.MOVE: move,
            K.SCHEDULE: torch.full((b,), schedule, dtype=torch.int64),
            K.OFFLOAD: torch.full((b,), offload, dtype=torch.int64),
        },
        batch_size=[b],
    )


def step(env: UAVDataCollectionEnv, td: TensorDict, **act) -> TensorDict:
    """One slot from ``td`` with the given action; returns the next root tensordict."""
    td = td.clone()
    td.update(action(env, **act))
    return env.step(td)["next"]


@pytest.fixture
def conf_dir() -> Path:
    return CONF_DIR
