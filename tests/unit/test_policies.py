"""Heuristic policies: actions valid, the AoI heuristic's choices, and it beats random."""

import math

import pytest
import torch

from tests.conftest import ALWAYS_ARRIVE, make_env, step
from uav_torchrl.agents.heuristics import greedy_policy, idle_policy, random_policy
from uav_torchrl.envs import keys as K
from uav_torchrl.training.evaluation import evaluate_policy


def test_actions_stay_in_the_action_spec():
    env = make_env(16, n_sensors=4, max_sensors=7)
    for make in (greedy_policy, random_policy, idle_policy):
        td = env.rollout(100, make(env), break_when_any_done=False)
        assert env.full_action_spec.is_in(td.select(*env.action_keys)[:, -1])
        assert td[K.SCHEDULE].max() <= 4  # never a padded SN


def test_greedy_targets_the_stalest_holding_sensor():
    env = make_env(
        1,
        n_sensors=3,
        sensor_positions=[[0.0, 100.0], [100.0, 160.0], [50.0, 50.0]],
        **ALWAYS_ARRIVE,
        snr_threshold_db=-100.0,
        initial_aoi=5.0,
    )
    policy = greedy_policy(env)
    td = step(env, env.reset())  # all hold a packet, all AoI 6: tie -> SN 1
    out = policy(td.clone())
    assert out[K.SCHEDULE].item() == 1 and out[K.OFFLOAD].item() == 1
    assert out[K.MOVE][0, 0].item() == env.config.max_speed
    # SN 1 is due south (heading -pi/2); the turn is clipped to -max_turn
    assert out[K.MOVE][0, 1].item() == pytest.approx(-env.config.max_turn)
    td = step(env, td, schedule=1, offload=1)  # SN 1 delivered: AoI 1; SN 2 becomes the target
    assert policy(td.clone())[K.SCHEDULE].item() == 2


def test_greedy_turns_toward_and_does_not_overshoot():
    env = make_env(1, n_sensors=1, sensor_positions=[[4.0, 160.0]])
    td = env.reset()
    out = greedy_policy(env)(td.clone())
    assert out[K.MOVE][0, 1].abs().item() < 1e-6  # due east, heading 0
    assert out[K.MOVE][0, 0].item() == 2 * 4.0 / 0.5  # lands on the sensor in one slot
    nxt = step(env, td, speed=out[K.MOVE][0, 0].item())
    torch.testing.assert_close(nxt[K.POSITION][0], torch.tensor([4.0, 160.0]))


def test_idle_hovers_at_the_dc():
    env = make_env(2)
    td = env.rollout(10, idle_policy(env))
    assert td["next", K.POSITION].eq(torch.tensor([0.0, 160.0])).all()
    assert not td["next", K.UAV_HAS_PACKET].any()


def test_random_uses_every_real_schedule_value():
    env = make_env(64, n_sensors=3, max_sensors=5)
    td = env.rollout(20, random_policy(env, seed=0))
    assert set(td[K.SCHEDULE].unique().tolist()) == {0, 1, 2, 3}
    assert td[K.MOVE][..., 1].abs().max() <= math.pi / 3


def test_greedy_beats_random_on_the_default_task():
    env = make_env(32, seed=0)
    greedy = evaluate_policy(env, greedy_policy(env), 32, 100)["cost"]["mean"]
    rand = evaluate_policy(env, random_policy(env), 32, 100)["cost"]["mean"]
    assert greedy < 0.95 * rand
