"""Each step of SPEC 1.3 and 1.4 in deterministic scenarios (certain arrivals, a channel that
never fails, a sensor at the DC)."""

import math

import pytest
import torch

from tests.conftest import ALWAYS_ARRIVE, RELIABLE, make_env, step
from uav_torchrl.envs import UAVDataCollectionEnv, UAVEnvConfig, physics
from uav_torchrl.envs import keys as K

DC = [0.0, 160.0]
CFG = UAVEnvConfig()
PHY = physics.Physics(CFG)
HOVER = CFG.slot_duration * PHY.propulsion_power(torch.tensor(0.0), torch.tensor(0.0)).item()


def scripted_env(**over):
    cfg = {
        "n_sensors": 2,
        "sensor_positions": [DC, [100.0, 100.0]],
        "solar_prob": 0.0,
        **ALWAYS_ARRIVE,
        **RELIABLE,
        **over,
    }
    return make_env(**cfg)


def test_reset_state():
    env = scripted_env(initial_aoi=3.0, initial_energy=4000.0)
    td = env.reset()
    assert td[K.POSITION].tolist() == [DC]
    assert td[K.SPEED].item() == 0 and td[K.HEADING].item() == 0 and td[K.MODE].item() == 1
    assert td[K.ENERGY].item() == 4000.0 and td[K.T].item() == 0
    assert td[K.AOI].tolist() == [[3.0, 3.0]]
    assert not td[K.SN_HAS_PACKET].any() and not td[K.UAV_HAS_PACKET].any()
    assert td[K.INFO_ENERGY].item() == 0 and not td[K.INFO_RESTORING].any()
    assert td[K.SCHEDULE_MASK].tolist() == [[True, True, True]]


def test_arrival_upload_offload_and_aoi():
    env = scripted_env()
    td = env.reset()
    # slot 1: both SNs sample; SN 1 (at the DC) uploads; no offload.
    td = step(env, td, schedule=1)
    assert td[K.SN_HAS_PACKET].tolist() == [[False, True]]
    assert td[K.SN_AGE].tolist() == [[0.0, 0.0]]
    assert td[K.UAV_HAS_PACKET].tolist() == [[True, False]]
    assert td[K.UAV_AGE].tolist() == [[1.0, 0.0]]  # U = Y + 1
    assert td[K.AOI].tolist() == [[1.0, 1.0]]
    # slot 2: offload only: the held packet (now 2 slots old) reaches the DC.
    td = step(env, td, offload=1)
    assert td[K.UAV_HAS_PACKET].tolist() == [[False, False]]
    assert td[K.AOI].tolist() == [[2.0, 2.0]]  # SN 1 delivered with U = 2, SN 2 grew to 2
    # slot 3: nothing done; AoI grows, SN ages restart on each arrival.
    td = step(env, td)
    assert td[K.AOI].tolist() == [[3.0, 3.0]] and td[K.SN_AGE].tolist() == [[0.0, 0.0]]


def test_uav_age_grows_and_delivery_sets_aoi_to_it():
    env = scripted_env()
    td = step(env, env.reset(), schedule=1)
    for _ in range(3):
        td = step(env, td)
    assert td[K.UAV_AGE][0, 0].item() == 4.0 and td[K.AOI][0, 0].item() == 4.0
    td = step(env, td, offload=1)
    assert td[K.AOI].tolist() == [[5.0, 5.0]] and td[K.UAV_AGE][0, 0].item() == 0.0


def test_upload_and_offload_in_one_slot():
    env = scripted_env(initial_aoi=10.0)
    td = step(env, env.reset(), schedule=1, offload=1)
    assert td[K.AOI].tolist() == [[1.0, 11.0]]
    assert not td[K.UAV_HAS_PACKET].any()


def test_sn_age_grows_without_arrivals():
    env = scripted_env(sample_rate=0.0)
    td = env.reset()
    for _ in range(3):
        td = step(env, td, schedule=1, offload=1)
    assert not td[K.SN_HAS_PACKET].any() and td[K.AOI].tolist() == [[3.0, 3.0]]


def test_energy_and_reward_of_a_slot():
    env = scripted_env()
    td = step(env, env.reset(), schedule=1, offload=1)
    e_c = HOVER + (CFG.slot_duration - CFG.schedule_duration) * 100.0
    assert td[K.INFO_ENERGY].item() == pytest.approx(e_c, rel=1e-5)
    assert td[K.ENERGY].item() == pytest.approx(CFG.battery_capacity - e_c, rel=1e-6)
    reward = -(1.0 * td[K.AOI].sum() + 10.0 * e_c) / CFG.horizon
    assert td[K.REWARD].item() == pytest.approx(reward.item(), rel=1e-5)
    # offloading without scheduling transmits for the whole slot
    td = step(env, td, offload=1)
    assert td[K.INFO_ENERGY].item() == pytest.approx(HOVER + CFG.slot_duration * 100.0, rel=1e-5)


def test_harvest_is_capped_at_capacity():
    env = scripted_env(solar_prob=1.0, initial_energy=5000.0)
    td = step(env, env.reset())
    expected = 5000.0 + physics.solar_energy(CFG.altitude, CFG) - HOVER
    assert td[K.ENERGY].item() == pytest.approx(expected, rel=1e-6)
    env = scripted_env(solar_prob=1.0)
    td = step(env, env.reset())
    expected = CFG.battery_capacity + physics.solar_energy(CFG.altitude, CFG) - HOVER
    assert td[K.ENERGY].item() == pytest.approx(expected, rel=1e-6)  # net below the cap
    # restoring on the ground: harvest only, until the battery is full
    env = scripted_env(solar_prob=1.0, energy_low=5950.0, energy_resume=6000.0)
    td = step(env, env.reset())
    assert td[K.MODE].item() == 0
    for _ in range(3):
        td = step(env, td)
    assert td[K.ENERGY].item() == CFG.battery_capacity and td[K.MODE].item() == 1


def test_flight_kinematics_and_propulsion_energy():
    env = scripted_env()
    td = step(env, env.reset(), speed=10.0, turn=math.pi / 6)
    heading = math.pi / 6
    expected = [DC[0] + 2.5 * math.cos(heading), DC[1] + 2.5 * math.sin(heading)]
    assert td[K.POSITION][0].tolist() == pytest.approx(expected, abs=1e-4)
    assert td[K.SPEED].item() == 10.0 and td[K.HEADING].item() == pytest.approx(heading)
    # energy of the accelerating slot uses the start-of-slot speed and a_c = 10 / 0.5
    p = PHY.propulsion_power(torch.tensor(0.0), torch.tensor(20.0)).item()
    assert td[K.INFO_ENERGY].item() == pytest.approx(CFG.slot_duration * p, rel=1e-5)
    td2 = step(env, td, speed=10.0, turn=0.0)
    assert td2[K.POSITION][0].tolist() == pytest.approx(
        [expected[0] + 5.0 * math.cos(heading), expected[1] + 5.0 * math.sin(heading)], abs=1e-4
    )


def test_heading_wraps_modulo_two_pi():
    env = scripted_env()
    td = env.reset()
    for _ in range(7):
        td = step(env, td, turn=-math.pi / 3)
    assert td[K.HEADING].item() == pytest.approx(2 * math.pi - 7 * math.pi / 3 + 2 * math.pi)


def test_clipping_of_speed_turn_and_area():
    env = scripted_env()
    td = step(env, env.reset(), speed=50.0, turn=3.0)
    assert td[K.SPEED].item() == CFG.max_speed
    assert td[K.HEADING].item() == pytest.approx(CFG.max_turn)
    td = step(env, env.reset(), speed=-5.0, turn=-3.0)
    assert td[K.SPEED].item() == 0.0
    assert td[K.HEADING].item() == pytest.approx(2 * math.pi - CFG.max_turn)
    # fly west from x = 0 and north past y = L: the position stays inside the area
    td = env.reset()
    for turn in (math.pi / 3, math.pi / 3, math.pi / 3):
        td = step(env, td, speed=20.0, turn=turn)
    for _ in range(10):
        td = step(env, td, speed=20.0)
    x, y = td[K.POSITION][0].tolist()
    assert x == 0.0 and 0.0 <= y <= CFG.area_size
    td = env.reset()
    td = step(env, td, speed=20.0, turn=math.pi / 3)
    td = step(env, td, speed=20.0, turn=math.pi / 6)
    for _ in range(10):
        td = step(env, td, speed=20.0)
    assert td[K.POSITION][0, 1].item() == CFG.area_size


def test_restoring_mode_entry_and_exit():
    er_air, er_ground = (physics.solar_energy(h, CFG) for h in (CFG.altitude, 0.0))
    env = scripted_env(solar_prob=1.0, initial_energy=1050.0, energy_resume=1100.0)
    td = step(env, env.reset(), speed=10.0)
    e1 = 1050.0 + er_air - td[K.INFO_ENERGY].item()
    assert e1 < CFG.energy_low
    assert td[K.MODE].item() == 0 and td[K.SPEED].item() == 0.0 and not td[K.INFO_RESTORING].any()
    landed = td[K.POSITION].clone()
    slots = math.ceil((1100.0 - e1) / er_ground)
    for i in range(slots):
        td = step(env, td, speed=20.0, turn=1.0, schedule=1, offload=1)
        assert td[K.INFO_RESTORING].all() and td[K.INFO_ENERGY].item() == 0.0
        assert torch.equal(td[K.POSITION], landed) and not td[K.UAV_HAS_PACKET].any()
        assert td[K.ENERGY].item() == pytest.approx(e1 + (i + 1) * er_ground, rel=1e-5)
        assert td[K.MODE].item() == (1.0 if i == slots - 1 else 0.0)
    assert td[K.AOI].tolist() == [[1.0 + slots, 1.0 + slots]]
    assert td[K.SN_HAS_PACKET].all()  # arrivals continue while restoring
    td = step(env, td)  # working again: hovering draws energy
    assert not td[K.INFO_RESTORING].any() and td[K.INFO_ENERGY].item() == pytest.approx(HOVER)


def test_padded_sensors_are_ignored():
    env = make_env(
        n_sensors=2,
        max_sensors=4,
        sensor_positions=[DC, [50.0, 50.0]],
        **ALWAYS_ARRIVE,
        **RELIABLE,
        solar_prob=0.0,
    )
    td = env.reset()
    assert td[K.SCHEDULE_MASK].tolist() == [[True, True, True, False, False]]
    assert td[K.SENSOR_MASK].tolist() == [[True, True, False, False]]
    td = step(env, td, schedule=4, offload=1)  # a padded SN: nothing received, still listens
    assert td[K.SN_HAS_PACKET].tolist() == [[True, True, False, False]]
    assert td[K.AOI].tolist() == [[1.0, 1.0, 0.0, 0.0]]
    assert not td[K.UAV_HAS_PACKET].any()
    tx = (CFG.slot_duration - CFG.schedule_duration) * 100.0
    assert td[K.INFO_ENERGY].item() == pytest.approx(HOVER + tx, rel=1e-5)
    reward = -(2.0 + 10.0 * td[K.INFO_ENERGY].item()) / CFG.horizon
    assert td[K.REWARD].item() == pytest.approx(reward, rel=1e-5)
    n = env.config.n_max
    obs = td[K.OBSERVATION][0]
    padded = [3, 4, n + 4, n + 5]  # dx and dy of SN 3 and 4 (blocks [dx_0..dx_N, dy_0..dy_N])
    for block in range(5):  # Y, sn_has, U, uav_has, delta
        padded += [2 * n + 5 + block * n + 2, 2 * n + 5 + block * n + 3]
    assert obs[padded].eq(0).all()


def test_observation_layout_and_scaling():
    env = scripted_env(initial_aoi=0.0)
    td = step(env, env.reset(), speed=10.0, schedule=1)
    obs, n, L = td[K.OBSERVATION][0], 2, CFG.area_size
    pos = td[K.POSITION][0]
    assert obs.shape == (7 * n + 8,)
    rel = (pos - torch.cat([torch.tensor([DC]), td[K.SENSORS][0]])) / L  # [N + 1, 2], DC first
    torch.testing.assert_close(obs[:6], rel.T.flatten())  # [dx_0..dx_N, dy_0..dy_N]
    assert obs[6].item() == pytest.approx(0.5)  # v / v_max
    assert obs[7].item() == pytest.approx(1.0) and obs[8].item() == pytest.approx(0.0)
    torch.testing.assert_close(obs[9:11], td[K.SN_AGE][0] / 100)
    torch.testing.assert_close(obs[11:13], td[K.SN_HAS_PACKET][0].float())
    torch.testing.assert_close(obs[13:15], td[K.UAV_AGE][0] / 100)
    torch.testing.assert_close(obs[15:17], td[K.UAV_HAS_PACKET][0].float())
    torch.testing.assert_close(obs[17:19], td[K.AOI][0] / 100)
    assert obs[19].item() == pytest.approx(td[K.ENERGY].item() / 6000)
    assert obs[20].item() == 1.0 and obs[21].item() == pytest.approx(0.01)


def test_episode_ends_after_horizon():
    env = scripted_env(horizon=5)
    td = env.rollout(5, break_when_any_done=False)
    assert td["next", K.DONE].squeeze(-1).tolist() == [[False] * 4 + [True]]
    assert torch.equal(td["next", K.TERMINATED], td["next", K.DONE])
    assert not td["next", K.TRUNCATED].any()
    assert td["next", K.T][0, -1].item() == 5


@pytest.mark.parametrize(
    ("key", "value", "allowed"),
    [("schedule", 3, "{0..2}"), ("schedule", -1, "{0..2}"), ("offload", 2, "{0, 1}")],
)
def test_out_of_range_discrete_action_is_an_error(key, value, allowed):
    env = scripted_env()
    td = env.reset()
    with pytest.raises(ValueError, match=rf"action {key} out of range.*allowed {allowed}"):
        step(env, td, **{key: value})


@pytest.mark.parametrize("kernel", ["torch", "cpp"])
@pytest.mark.parametrize(("speed", "turn"), [(float("nan"), 0.0), (5.0, float("inf"))])
def test_non_finite_move_is_an_error_naming_the_leaf(kernel, speed, turn):
    env = UAVDataCollectionEnv(UAVEnvConfig(n_sensors=2), batch_size=[3], seed=0, kernel=kernel)
    td = env.reset()
    pattern = r"action \('action', 'move'\) is not finite: got \['(nan|inf)'\]"
    with pytest.raises(ValueError, match=pattern):
        step(env, td, speed=speed, turn=turn)
    assert torch.isfinite(env.get_state()["energy"]).all()  # the state is untouched


def test_step_before_reset_is_an_error():
    env = scripted_env()
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(env.full_action_spec.rand().update(env.full_observation_spec.zero()))
