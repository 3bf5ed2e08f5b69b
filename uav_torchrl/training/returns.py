"""The running return of every collecting env's episode, kept by the trainer across batches
(the ``train/return`` metric), instead of TorchRL's ``RewardSum`` transform on the env: the
transform cloned the step's tensordict at every step (a tenth of collection's time) for a
number that only the metrics read. The sums are the transform's, step by step in float32, so
the logged returns are the same to the bit."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torch import Tensor

from uav_torchrl.envs import keys as K


class EpisodeReturns:
    """The return so far of each of ``num_envs`` envs' current episode.

    A batch ``[num_envs, T]`` laid out as the single collector's (env ``b`` in row ``b`` of
    every batch) adds its rewards step by step; an episode that ends (``("next", "done")``)
    hands its return over and its env starts from 0.
    """

    def __init__(self, num_envs: int, device: torch.device | str = "cpu") -> None:
        self.running = torch.zeros(num_envs, device=device)

    def consume(self, batch: TensorDictBase) -> Tensor:
        """The returns ``[n]`` of the episodes that ended in ``batch``, by env, then by step
        (the order of ``("next", "episode_reward")[done]`` under the transform)."""
        reward = batch.get(("next", K.REWARD)).reshape(*batch.shape[:2], -1)[..., 0]
        done = batch.get(("next", K.DONE)).reshape(*batch.shape[:2], -1)[..., 0]
        if reward.shape[0] != self.running.shape[0]:
            raise ValueError(f"a batch of {reward.shape[0]} envs for the returns of "
                             f"{self.running.shape[0]}")  # fmt: skip
        so_far, running = torch.empty_like(reward), self.running
        for t in range(reward.shape[1]):
            running = running + reward[:, t]
            so_far[:, t] = running
            running = running.masked_fill(done[:, t], 0.0)
        self.running = running
        return so_far[done]

    def reset(self, index: Tensor) -> None:
        """The envs ``index`` start a new episode (a partial reset of the collector's envs)."""
        self.running[index] = 0.0

    def state_dict(self) -> Tensor:
        return self.running.clone()

    def load_state_dict(self, running: Tensor) -> None:
        self.running = running.reshape(self.running.shape).to(self.running)
