"""Physics functions against the SPEC section 2 sanity figures and closed forms."""

import math

import pytest
import torch

from uav_torchrl.envs import UAVEnvConfig, physics

CFG = UAVEnvConfig()


@pytest.mark.parametrize(("speed", "power"), [(0.0, 172.39), (10.0, 136.47), (20.0, 231.00)])
def test_propulsion_power_sanity_figures(speed, power):
    p = physics.propulsion_power(torch.tensor(speed), torch.tensor(0.0), CFG)
    assert p.item() == pytest.approx(power, abs=0.01)


def test_hover_energy_per_slot():
    p = physics.propulsion_power(torch.tensor(0.0), torch.tensor(0.0), CFG)
    assert (CFG.slot_duration * p).item() == pytest.approx(86.19, abs=0.01)


def test_acceleration_costs_power():
    v = torch.tensor(10.0)
    assert physics.propulsion_power(v, torch.tensor(5.0), CFG) > physics.propulsion_power(
        v, torch.tensor(0.0), CFG
    )


def test_solar_energy_sanity_figure():
    assert physics.solar_energy(CFG.altitude, CFG) == pytest.approx(23.76, abs=0.01)
    assert physics.solar_energy(0.0, CFG) < physics.solar_energy(CFG.altitude, CFG)


def test_los_probability_closed_form():
    d = torch.tensor([0.0, 50.0, 150.0, 400.0])
    theta = torch.rad2deg(torch.asin(CFG.altitude / torch.sqrt(d**2 + CFG.altitude**2)))
    expected = 1.0 / (1.0 + CFG.los_a * torch.exp(-CFG.los_b * (theta - CFG.los_a)))
    torch.testing.assert_close(physics.los_probability(d, CFG), expected)
    assert torch.all(physics.los_probability(d, CFG).diff() < 0)


def test_large_scale_gain():
    d = torch.tensor([0.0, 100.0])
    los = torch.tensor([True, False])
    dist = torch.sqrt(d**2 + CFG.altitude**2)
    expected = 1e-6 * dist ** (-2.3) * torch.tensor([1.0, 0.2])
    torch.testing.assert_close(physics.large_scale_gain(d, los, CFG), expected)


def test_rate_and_units():
    assert physics.dbm_to_watt(-100.0) == pytest.approx(1e-13)
    assert physics.db_to_linear(2.0) == pytest.approx(10**0.2)
    gain, fading = torch.tensor(1e-11), torch.tensor(1.0)
    rate = physics.transmission_rate(gain, fading, CFG)
    assert rate.item() == pytest.approx(5e6 * math.log2(1 + 1e-11 / 1e-13), rel=1e-5)


def test_success_probability_limits():
    d = torch.tensor([0.0, 100.0, 300.0])
    p = physics.success_probability(d, physics.db_to_linear(2.0), CFG.sensor_tx_power, CFG)
    assert torch.all((p > 0) & (p < 1)) and torch.all(p.diff() < 0)
    assert physics.success_probability(d, 0.0, 1.0, CFG).eq(1).all()
