"""The trainer's running episode returns are TorchRL's ``RewardSum`` to the bit, across batches,
partial resets and a checkpoint (what ``train/return`` logs)."""

from __future__ import annotations

import pytest
import torch
from torchrl.collectors import Collector
from torchrl.envs import RewardSum, TransformedEnv

from uav_torchrl.envs import UAVDataCollectionEnv, UAVEnvConfig
from uav_torchrl.training.returns import EpisodeReturns


def _collector(env, frames: int) -> Collector:
    policy = lambda td: td.update(env.full_action_spec.rand())  # noqa: E731
    return Collector(env, policy, frames_per_batch=frames, total_frames=-1,
                     auto_register_policy_transforms=False)  # fmt: skip


@pytest.mark.parametrize("steps", [7, 12])  # batches that cut episodes, or hold whole ones
def test_the_running_returns_are_reward_sums_to_the_bit(steps):
    torch.manual_seed(0)
    config = UAVEnvConfig(n_sensors=3, horizon=12)
    summed = TransformedEnv(UAVDataCollectionEnv(config, batch_size=[4], seed=3),
                            RewardSum(in_keys=["reward"], out_keys=["episode_reward"]))  # fmt: skip
    collector = _collector(summed, 4 * steps)
    returns = EpisodeReturns(4)
    seen = 0
    for i, batch in enumerate(collector):
        done = batch.get(("next", "done")).squeeze(-1)
        expected = batch.get(("next", "episode_reward"))[done].reshape(-1)
        got = returns.consume(batch)
        assert torch.equal(got, expected)
        seen += done.sum().item()
        if i == 2:  # a partial reset, as trainer.stagger does
            collector.reset(index=torch.tensor([1, 2]))
            returns.reset(torch.tensor([1, 2]))
        if i == 4:  # a checkpoint and a resume
            state = returns.state_dict()
            returns = EpisodeReturns(4)
            returns.load_state_dict(state)
        if i == 8:
            break
    collector.shutdown()
    assert seen >= 8


def test_a_batch_of_other_envs_is_refused():
    batch = UAVDataCollectionEnv(UAVEnvConfig(n_sensors=2, horizon=3), batch_size=[2]).rollout(
        3, break_when_any_done=False
    )
    with pytest.raises(ValueError, match="a batch of 2 envs for the returns of 5"):
        EpisodeReturns(5).consume(batch)
