"""The attention encoder of the CADRL actor (``agent.actor.encoder=attention``): pooled values
of the existing sensors only, the same for any order of them, and a bad option names its field."""

import pytest
import torch

from tests.conftest import make_env
from tests.integration.test_train import composed, run
from uav_torchrl.components import make_agent
from uav_torchrl.envs import keys as K
from uav_torchrl.errors import ConfigError
from uav_torchrl.modules import SensorAttention


def test_padded_sensors_take_no_attention_and_the_order_of_the_sensors_does_not_matter():
    torch.manual_seed(0)
    env = make_env(3, n_sensors=4, max_sensors=6)
    td = env.rollout(5, break_when_any_done=False)[:, -1]
    obs, mask = td.get(K.OBSERVATION), td.get(K.SCHEDULE_MASK)
    attention = SensorAttention(6, cells=(16, 8), heads=3)
    out = attention(obs, mask)
    assert out.shape == (3, attention.out_features) == (3, 3 * (8 + 3))
    noisy = obs.clone()
    aoi = 2 * 7 + 3 + 4 * 6  # the first AoI column (delta / T of SN 1; SNs 5, 6 are padded)
    noisy[:, aoi + 4 : aoi + 6] = 7.0  # garbage in the padded SNs' features changes nothing
    assert torch.allclose(attention(noisy, mask), out)
    # swap SNs 1 and 2 in every per-sensor block: the pooled values stay
    perm = torch.arange(obs.shape[-1])
    for start in (1, 8):  # dx, dy (the DC first)
        perm[start + 0], perm[start + 1] = start + 1, start + 0
    for block in range(5):
        first = 2 * 7 + 3 + block * 6
        perm[first], perm[first + 1] = first + 1, first
    torch.testing.assert_close(attention(obs[:, perm], mask), out)


def test_the_actor_with_the_encoder_acts_and_names_bad_options(tmp_path):
    env = make_env(2, n_sensors=4)
    cfg = composed("agent.actor.encoder=attention", "agent.actor.trunk.cells=[16]",
                   "agent.actor.scorer_cells=[8]")  # fmt: skip
    agent = make_agent(cfg.agent, env=env, device="cpu")
    assert env.full_action_spec.is_in(env.rollout(3, agent.policy)[:, -1].select(*env.action_keys))
    with pytest.raises(ConfigError, match=r"agent\.actor\.encoder='transformer'"):
        run(tmp_path, "agent.actor.encoder=transformer")
