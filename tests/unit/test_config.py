"""UAVEnvConfig: defaults, derived values and a clear error for every bad value."""

import dataclasses
import math

import pytest

from uav_torchrl.envs import UAVEnvConfig

BAD = [
    ("n_sensors", 0),
    ("n_sensors", 2.5),
    ("max_sensors", 5),
    ("area_size", 0.0),
    ("area_size", -1.0),
    ("dc_position", [0.0, 250.0]),
    ("dc_position", [1.0]),
    ("sensor_positions", [[1.0, 1.0]]),
    ("sensor_positions", [[1.0, 1.0]] * 19 + [[300.0, 0.0]]),
    ("task_seed", 1.5),
    ("sample_rate", -0.1),
    ("sample_rate", math.inf),
    ("horizon", 0),
    ("slot_duration", 0.0),
    ("schedule_duration", 0.5),
    ("schedule_duration", -0.1),
    ("altitude", 0.0),
    ("max_speed", 0.0),
    ("max_turn", 0.0),
    ("max_turn", 4.0),
    ("tx_power", 0.0),
    ("sensor_tx_power", -1.0),
    ("bandwidth", 0.0),
    ("los_a", 0.0),
    ("los_b", -1.0),
    ("ref_gain_db", math.nan),
    ("nlos_attenuation", 0.0),
    ("nlos_attenuation", 1.5),
    ("path_loss_exponent", 0.0),
    ("noise_dbm", math.inf),
    ("snr_threshold_db", math.nan),
    ("packet_bits", 0.0),
    ("rotors", 0),
    ("blade_drag", -0.1),
    ("thrust_coef", 0.0),
    ("solidity", 0.0),
    ("air_density", 0.0),
    ("disc_area", 0.0),
    ("fuselage_drag_ratio", -1.0),
    ("induced_power_factor", -1.0),
    ("fuselage_area", -1.0),
    ("mass", 0.0),
    ("gravity", -9.8),
    ("energy_low", -1.0),
    ("energy_resume", 500.0),
    ("battery_capacity", 2000.0),
    ("initial_energy", 7000.0),
    ("initial_energy", -1.0),
    ("solar_prob", 1.5),
    ("solar_prob", -0.1),
    ("solar_efficiency", 2.0),
    ("panel_area", -1.0),
    ("solar_irradiance", -1.0),
    ("atm_max_transmittance", 1.2),
    ("atm_extinction", -0.1),
    ("scale_height", 0.0),
    ("aoi_weight", -1.0),
    ("energy_weight", -1.0),
    ("initial_aoi", -1.0),
    ("horizon", True),
    ("area_size", "big"),
]


@pytest.mark.parametrize(("name", "value"), BAD)
def test_bad_value_names_the_field(name, value):
    with pytest.raises(ValueError, match=name.split("_")[0]) as err:
        UAVEnvConfig(**{name: value})
    assert name in str(err.value) or "energy thresholds" in str(err.value)


def test_every_range_checked_field_has_a_bad_case():
    checked = {name for name, _ in BAD}
    fields = {f.name for f in dataclasses.fields(UAVEnvConfig)}
    assert fields - checked == set()


def test_error_gives_allowed_range():
    with pytest.raises(ValueError, match=r"solar_prob=1.5 out of range: allowed \[0, 1\]"):
        UAVEnvConfig(solar_prob=1.5)
    with pytest.raises(ValueError, match=r"max_turn=4.0 out of range: allowed \(0, 3.14159\]"):
        UAVEnvConfig(max_turn=4.0)


def test_unknown_field_lists_the_known_ones():
    with pytest.raises(
        ValueError, match=r"unknown field\(s\) \['n_sensor'\]; allowed: .*n_sensors"
    ):
        UAVEnvConfig.from_dict({"n_sensor": 3})


def test_derived_values_and_round_trip():
    cfg = UAVEnvConfig(n_sensors=3, max_sensors=5, sensor_positions=[[1, 2], [3, 4], [5, 6]])
    assert cfg.n_max == 5 and cfg.e_init == 6000.0 and cfg.observation_dim == 43
    assert cfg.sensor_positions == ((1.0, 2.0), (3.0, 4.0), (5.0, 6.0))
    assert UAVEnvConfig.from_dict(cfg.to_dict()) == cfg
    assert UAVEnvConfig().n_max == 20 and UAVEnvConfig(initial_energy=10.0).e_init == 10.0
