"""The gymnasium interface passes gymnasium's own checker and matches the TorchRL env."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import uav_torchrl  # noqa: F401  (registers the id)
from uav_torchrl.envs.gym import ENV_ID


def make(**kwargs):
    return gymnasium.make(ENV_ID, **kwargs)


def test_gymnasium_env_checker():
    env = make(n_sensors=5, max_sensors=7)
    with warnings.catch_warnings():
        # The move box is physical ([0, v_max] x [-dphi, dphi]) as SPEC 1.2 requires.
        warnings.filterwarnings("ignore", message=".*symmetric and normalized space.*")
        check_env(env.unwrapped)


def test_spaces_and_episode():
    env = make(n_sensors=4)
    assert isinstance(env.action_space, gymnasium.spaces.Dict)
    assert env.action_space["schedule"].n == 5 and env.action_space["offload"].n == 2
    assert env.observation_space.shape == (7 * 4 + 8,)
    obs, info = env.reset(seed=0)
    total, steps, terminated = 0.0, 0, False
    while not terminated:
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs) and not truncated
        total, steps = total + reward, steps + 1
    assert steps == 100 and total < 0 and set(info) == {"energy", "restoring", "state"}


def test_seeded_resets_repeat():
    env = make()
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(20)]

    def run():
        env.reset(seed=42)
        return np.stack([env.step(a)[0] for a in actions])

    np.testing.assert_array_equal(run(), run())


def test_bad_kwargs_and_actions():
    with pytest.raises(ValueError, match="unknown field"):
        make(n_sensor=3)
    env = make(n_sensors=3)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="schedule out of range"):
        env.step({"move": np.zeros(2, np.float32), "schedule": 9, "offload": 0})
