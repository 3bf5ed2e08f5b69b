"""Physics functions against the SPEC section 2 sanity figures and closed forms."""

import math

import pytest
import torch

from uav_torchrl.envs import UAVEnvConfig, physics

CFG = UAVEnvConfig()
PHY = physics.Physics(CFG)


@pytest.mark.parametrize(("speed", "power"), [(0.0, 172.39), (10.0, 136.47), (20.0, 231.00)])
def test_propulsion_power_sanity_figures(speed, power):
    p = PHY.propulsion_power(torch.tensor(speed), torch.tensor(0.0))
    assert p.item() == pytest.approx(power, abs=0.01)


def test_hover_energy_per_slot():
    p = PHY.propulsion_power(torch.tensor(0.0), torch.tensor(0.0))
    assert (CFG.slot_duration * p).item() == pytest.approx(86.19, abs=0.01)


def test_acceleration_costs_power():
    v = torch.tensor(10.0)
    assert PHY.propulsion_power(v, torch.tensor(5.0)) > PHY.propulsion_power(v, torch.tensor(0.0))


def test_solar_energy_sanity_figure():
    assert physics.solar_energy(CFG.altitude, CFG) == pytest.approx(23.76, abs=0.01)
    assert physics.solar_energy(0.0, CFG) < physics.solar_energy(CFG.altitude, CFG)


def test_los_probability_closed_form():
    d = torch.tensor([0.0, 50.0, 150.0, 400.0])
    theta = torch.rad2deg(torch.asin(CFG.altitude / torch.sqrt(d**2 + CFG.altitude**2)))
    expected = 1.0 / (1.0 + CFG.los_a * torch.exp(-CFG.los_b * (theta - CFG.los_a)))
    torch.testing.assert_close(PHY.los_probability(d), expected)
    assert torch.all(PHY.los_probability(d).diff() < 0)


def test_large_scale_gain():
    d = torch.tensor([0.0, 100.0])
    los = torch.tensor([True, False])
    dist = torch.sqrt(d**2 + CFG.altitude**2)
    expected = 1e-6 * dist ** (-2.3) * torch.tensor([1.0, 0.2])
    torch.testing.assert_close(PHY.large_scale_gain(d, los), expected)


def test_rate_and_units():
    assert physics.dbm_to_watt(-100.0) == pytest.approx(1e-13)
    assert physics.db_to_linear(2.0) == pytest.approx(10**0.2)
    gain, fading = torch.tensor(1e-11), torch.tensor(1.0)
    rate = PHY.transmission_rate(gain, fading)
    assert rate.item() == pytest.approx(5e6 * math.log2(1 + 1e-11 / 1e-13), rel=1e-5)


def test_success_probability_limits():
    d = torch.tensor([0.0, 100.0, 300.0])
    p = PHY.success_probability(d, physics.db_to_linear(2.0), CFG.sensor_tx_power)
    assert torch.all((p > 0) & (p < 1)) and torch.all(p.diff() < 0)
    assert PHY.success_probability(d, 0.0, 1.0).eq(1).all()


def test_propulsion_matches_the_independent_numpy_formula_with_acceleration():
    """eq:Energy_Consumption and eq:Thrust_rotor as written out in the benchmark's numpy env."""
    import numpy as np

    from uav_torchrl.bench.numpy_env import NumpyUAVEnv

    reference = NumpyUAVEnv(CFG, np.zeros((1, 2)))
    for v, a in [(0.0, 4.0), (7.0, -3.0), (15.0, 10.0), (20.0, -40.0)]:
        got = PHY.propulsion_power(torch.tensor(v), torch.tensor(a)).item()
        assert got == pytest.approx(reference.power(v, a), rel=1e-5)
