"""Heuristic policies: actions valid, the AoI heuristic's choices, and it beats random."""

import math

import pytest
import torch

from tests.conftest import ALWAYS_ARRIVE, make_env, step
from uav_torchrl.agents.heuristics import (
    TUNING_SEED_OFFSET,
    greedy_policy,
    idle_policy,
    random_policy,
    tune_greedy_speed,
)
from uav_torchrl.agents.planner import planner_policy
from uav_torchrl.envs import keys as K
from uav_torchrl.errors import ConfigError
from uav_torchrl.evaluate import evaluate_baselines
from uav_torchrl.training.evaluation import evaluate_episodes, evaluate_policy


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


def test_greedy_speed_caps_the_flight_and_cruise_never_hovers():
    env = make_env(1, n_sensors=1, sensor_positions=[[100.0, 160.0]])
    td = env.reset()
    assert greedy_policy(env, speed=10.0)(td.clone())[K.MOVE][0, 0].item() == 10.0
    near = make_env(1, n_sensors=1, sensor_positions=[[1.0, 160.0]])
    td = near.reset()
    assert greedy_policy(near, speed=10.0)(td.clone())[K.MOVE][0, 0].item() == 4.0  # lands
    assert greedy_policy(near, speed=10.0, cruise=True)(td.clone())[K.MOVE][0, 0].item() == 10.0
    rollout = near.rollout(30, greedy_policy(near, speed=10.0, cruise=True))
    assert rollout[K.MOVE][..., 0].eq(10.0).all()  # circles the sensor at 10 m/s


@pytest.mark.parametrize("speed", [0.0, -1.0, 25.0, "fast"])
def test_a_bad_greedy_speed_names_the_field(speed):
    with pytest.raises(ConfigError, match=r"policy\.speed=.* allowed a number in \(0, 20\]"):
        greedy_policy(make_env(1), speed=speed)


def test_the_tuned_heuristic_picks_the_speed_of_lowest_cost_on_other_episodes():
    env = make_env(16, seed=0)
    speed = tune_greedy_speed(env, seed=3, episodes=16, speeds=(6.0, 10.0, 20.0))
    costs = {}
    for v in (6.0, 10.0, 20.0):
        env.set_seed(3 + TUNING_SEED_OFFSET)
        costs[v] = evaluate_policy(env, greedy_policy(env, v, cruise=True), 16, 100)["cost"]["mean"]
    assert speed == min(costs, key=costs.get) == 10.0
    played = evaluate_baselines(env, seed=3, episodes=16)
    assert set(played) == {"greedy", "greedy_tuned", "greedy_gain", "random"}
    assert played["greedy_tuned"]["speed"].eq(10.0).all()
    assert played["greedy_tuned"]["cost"].mean() < 0.9 * played["greedy"]["cost"].mean()
    assert played["greedy_gain"]["cost"].mean() < played["greedy_tuned"]["cost"].mean()


def test_the_baselines_add_the_planner_on_the_same_episodes():
    env = make_env(4, seed=0, n_sensors=5, horizon=30)
    played = evaluate_baselines(env, seed=2, episodes=4, planner=True)
    assert set(played) == {"greedy", "greedy_tuned", "greedy_gain", "random", "planner"}
    assert played["planner"]["seconds_per_episode"].gt(0).all()
    env.set_seed(2)  # the planner played the episodes every heuristic played
    again = evaluate_episodes(
        env,
        planner_policy(env, base_speed=played["greedy_tuned"]["speed"][0].item(), seed=2),
        4,
        30,
    )
    torch.testing.assert_close(again["cost"], played["planner"]["cost"])


def test_an_evaluation_plays_a_probabilistic_actor_without_its_log_prob_and_restores_it():
    from hydra import compose, initialize_config_dir

    from tests.conftest import CONF_DIR
    from uav_torchrl.components import make_agent

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["agent=cadrl", "env.n_sensors=5"])
    env = make_env(4, n_sensors=5)
    policy = make_agent(cfg.agent, env=env, device="cpu").policy
    seen = []
    policy.register_forward_hook(lambda _, __, out: seen.append(set(out.keys(True, True))))
    torch.manual_seed(0)
    evaluate_episodes(env, policy, 4, 100)
    assert seen and not any(any("log_prob" in str(k) for k in keys) for keys in seen)
    torch.manual_seed(0)
    td = policy(env.reset())  # as collection calls it: the log-probability the losses read
    assert any("log_prob" in str(k) for k in td.keys(True, True))
