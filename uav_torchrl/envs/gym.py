"""Gymnasium interface: one UAV environment behind ``gymnasium.make``.

``gymnasium.make("uav_torchrl/UAVDataCollection-v0", **env_kwargs)`` (after ``import uav_torchrl``)
gives a single environment whose keyword arguments are the :class:`UAVEnvConfig` names. It runs
the batched TorchRL env with ``B = 1`` on the CPU, so both share one implementation of the model.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from tensordict import TensorDict

from uav_torchrl.envs import keys as K
from uav_torchrl.envs.config import UAVEnvConfig
from uav_torchrl.envs.uav_env import UAVDataCollectionEnv

ENV_ID = "uav_torchrl/UAVDataCollection-v0"


class UAVGymEnv(gymnasium.Env):
    """Gymnasium view of :class:`UAVDataCollectionEnv`.

    Action: ``Dict(move=Box([0, -max_turn], [max_speed, max_turn]), schedule=Discrete(N_max + 1),
    offload=Discrete(2))``. Observation: the flat ``Box`` of SPEC 1.5. ``info`` carries the slot's
    energy ``e_c`` (J), the restoring flag and the raw state arrays under ``"state"``.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 (gymnasium API)

    def __init__(self, render_mode: str | None = None, **env_kwargs: Any) -> None:
        if render_mode is not None:
            raise ValueError(f"render_mode={render_mode!r} is not supported: allowed None")
        self.config = UAVEnvConfig.from_dict(env_kwargs)
        self._env = UAVDataCollectionEnv(self.config, batch_size=[1], seed=0)
        cfg = self.config
        low, high = observation_bounds(cfg)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Dict(
            move=spaces.Box(
                np.array([0.0, -cfg.max_turn], dtype=np.float32),
                np.array([cfg.max_speed, cfg.max_turn], dtype=np.float32),
                dtype=np.float32,
            ),
            schedule=spaces.Discrete(cfg.n_max + 1),
            offload=spaces.Discrete(2),
        )
        self._seeded = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None or not self._seeded:
            self._env.set_seed(int(self.np_random.integers(0, 2**62)))
            self._seeded = True
        return self._unpack(self._env.reset())

    def step(self, action: dict[str, Any]) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        td = TensorDict(
            {
                K.MOVE: torch.as_tensor(np.asarray(action["move"], dtype=np.float32)).reshape(1, 2),
                K.SCHEDULE: torch.as_tensor(int(action["schedule"])).reshape(1),
                K.OFFLOAD: torch.as_tensor(int(action["offload"])).reshape(1),
            },
            batch_size=[1],
        )
        nxt = self._env.step(td)["next"]
        obs, info = self._unpack(nxt)
        terminated = bool(nxt[K.TERMINATED].item())
        return obs, float(nxt[K.REWARD].item()), terminated, False, info

    def _unpack(self, td: TensorDict) -> tuple[np.ndarray, dict[str, Any]]:
        obs = td[K.OBSERVATION][0].numpy().astype(np.float32)
        info = {
            "energy": float(td[K.INFO_ENERGY].item()),
            "restoring": bool(td[K.INFO_RESTORING].item()),
            "state": {k: v[0].numpy().copy() for k, v in td["state"].items()},
        }
        return obs, info


def observation_bounds(cfg: UAVEnvConfig) -> tuple[np.ndarray, np.ndarray]:
    """Per-feature bounds of the flat observation (SPEC 1.5 order). Ages are at most ``T`` slots
    and the AoI at most ``initial_aoi + T``; the battery fraction is at most 1 and stays above -1
    unless one slot could draw more than ``E_max`` beyond ``energy_low``."""
    n = cfg.n_max
    aoi_max = 1.0 + cfg.initial_aoi / cfg.horizon
    parts = [
        ([-1.0] * (2 * n + 2), [1.0] * (2 * n + 2)),  # relative positions / L
        ([0.0, -1.0, -1.0], [1.0, 1.0, 1.0]),  # v / v_max, cos, sin
        ([0.0] * 4 * n, [1.0] * 4 * n),  # Y / T, sn_has, U / T, uav_has
        ([0.0] * n, [aoi_max] * n),  # delta / T
        ([-1.0, 0.0, 0.0], [1.0, 1.0, 1.0]),  # E / E_max, mode, t / T
    ]
    low = np.concatenate([np.asarray(lo, dtype=np.float32) for lo, _ in parts])
    high = np.concatenate([np.asarray(hi, dtype=np.float32) for _, hi in parts])
    return low, high
