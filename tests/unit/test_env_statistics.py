"""Sampled randomness of the env against closed forms (binomial tolerance of 4.5 sigma)."""

import math

import pytest
import torch

from tests.conftest import ALWAYS_ARRIVE, make_env, step
from uav_torchrl.envs import UAVEnvConfig, physics
from uav_torchrl.envs import keys as K

B = 40_000


def assert_frequency(hits: torch.Tensor, p: float) -> None:
    freq = hits.float().mean().item()
    sigma = math.sqrt(max(p * (1 - p), 1e-12) / hits.numel())
    assert abs(freq - p) <= 4.5 * sigma + 1e-6, (freq, p)


@pytest.mark.parametrize("distance", [0.0, 60.0, 120.0, 200.0])
def test_uplink_success_probability_vs_distance(distance):
    env = make_env(
        B, seed=int(distance), n_sensors=1, sensor_positions=[[distance, 160.0]], **ALWAYS_ARRIVE
    )
    td = step(env, env.reset(), schedule=1)
    cfg = env.config
    p = (
        physics.Physics(cfg)
        .success_probability(torch.tensor(distance), physics.db_to_linear(2.0), cfg.sensor_tx_power)
        .item()
    )
    assert_frequency(td[K.UAV_HAS_PACKET][:, 0], p)


@pytest.mark.parametrize(("schedule_first", "tx_time"), [(True, 0.25), (False, 0.5)])
def test_offload_success_probability(schedule_first, tx_time):
    cfg_kwargs = dict(
        n_sensors=1,
        sensor_positions=[[0.0, 160.0]],
        snr_threshold_db=-100.0,
        tx_power=3e-5,
        initial_aoi=50.0,
        **ALWAYS_ARRIVE,
    )
    env = make_env(B, seed=7, **cfg_kwargs)
    td = env.reset()
    if schedule_first:  # upload and offload in the same slot: tau = tau0 - tau_s
        td = step(env, td, schedule=1, offload=1)
        delivered = td[K.AOI][:, 0] == 1.0
    else:  # upload, then offload alone: tau = tau0
        td = step(env, step(env, td, schedule=1), offload=1)
        delivered = td[K.AOI][:, 0] == 2.0
    cfg = env.config
    threshold = 2 ** (cfg.packet_bits / (cfg.bandwidth * tx_time)) - 1
    p = physics.Physics(cfg).success_probability(torch.tensor(0.0), threshold, cfg.tx_power).item()
    assert 0.2 < p < 0.9
    assert_frequency(delivered, p)


def test_harvest_frequency():
    env = make_env(B, seed=3, solar_prob=0.3, initial_energy=5000.0)
    td = step(env, env.reset())
    harvested = td[K.ENERGY][:, 0] + td[K.INFO_ENERGY][:, 0] > 5000.0 + 1.0
    assert_frequency(harvested, 0.3)
    gain = (td[K.ENERGY] + td[K.INFO_ENERGY] - 5000.0)[harvested]
    er = physics.solar_energy(UAVEnvConfig().altitude, UAVEnvConfig())
    torch.testing.assert_close(gain, torch.full_like(gain, er), atol=1e-3, rtol=0)


@pytest.mark.parametrize("rate", [0.1, 0.5, 2.0])
def test_arrival_frequency(rate):
    env = make_env(B // 10, seed=5, sample_rate=rate)
    td = step(env, env.reset())
    assert_frequency(td[K.SN_HAS_PACKET], 1 - math.exp(-rate))
