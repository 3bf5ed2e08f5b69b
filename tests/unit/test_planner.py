"""The planning reference (``policy=planner``) and the AoI heuristic that schedules by expected
gain (``policy=greedy_gain``): the planner is no worse than its base policy on seeded episodes,
its lookahead never draws from the evaluated episodes' stream, and bad options name the field."""

import math

import pytest
import torch

from tests.conftest import ALWAYS_ARRIVE, make_env, step
from uav_torchrl.agents.heuristics import UplinkGain, greedy_policy
from uav_torchrl.agents.planner import LOOKAHEAD_SEED_OFFSET, TEACHER_SEED_OFFSET, planner_policy
from uav_torchrl.envs import UAVDataCollectionEnv
from uav_torchrl.envs import keys as K
from uav_torchrl.errors import ConfigError
from uav_torchrl.training.evaluation import evaluate_episodes

SMALL = {"n_sensors": 6, "horizon": 40}


def test_the_planner_is_no_worse_than_its_base_policy_on_seeded_episodes():
    env = make_env(8, seed=3, **SMALL)
    costs = {}
    for name, policy in (("base", greedy_policy(env, 10.0, cruise=True, schedule="gain")),
                         ("planner", planner_policy(env, horizon=8, samples=4))):  # fmt: skip
        env.set_seed(3)
        costs[name] = evaluate_episodes(env, policy, 8, env.max_episode_steps)["cost"]
    assert costs["planner"].mean() <= costs["base"].mean()


@pytest.fixture
def words(monkeypatch):
    """Every slot's random words of every env: ``{id(env): [words [B, W], ...]}``."""
    seen: dict[int, list[torch.Tensor]] = {}
    for cls in [*UAVDataCollectionEnv.__subclasses__(), UAVDataCollectionEnv]:
        original = cls.__dict__.get("_words")
        if original is None:
            continue

        def recording(env, original=original):
            bits = original(env)
            seen.setdefault(id(env), []).append(bits.clone())
            return bits

        monkeypatch.setattr(cls, "_words", recording)
    return seen


def test_the_lookahead_never_touches_the_evaluated_episodes_stream(words):
    env = make_env(4, seed=11, **SMALL)
    planner = planner_policy(env, horizon=3, samples=2, targets=2, speeds=[10.0], seed=11)
    env.set_seed(11)
    env.rollout(20, planner, break_when_any_done=False)
    planned = words.pop(id(env))
    (lookahead,) = words.values()
    words.clear()
    env.set_seed(11)  # the same episodes with the base policy: the same draws, slot by slot
    env.rollout(20, greedy_policy(env, 10.0, cruise=True, schedule="gain"),
                break_when_any_done=False)  # fmt: skip
    assert torch.equal(torch.stack(planned), torch.stack(words[id(env)]))
    evaluated = set(torch.stack(planned).flatten().tolist())
    assert not evaluated & set(torch.cat(lookahead).flatten().tolist())
    assert planner._sim.get_rng_state().ne(env.get_rng_state()).any()


def test_the_candidates_of_a_future_share_its_draws(words):
    env = make_env(2, seed=0, **SMALL)
    planner = planner_policy(env, horizon=2, samples=3, targets=2, speeds=[8.0, 12.0])
    planner(env.reset())
    (drawn,) = (w for k, w in words.items() if k != id(env))
    bits = drawn[0].view(2, planner.candidates, 3, -1)  # rows x candidates x samples
    assert torch.equal(bits, bits[:, :1].expand_as(bits))  # common to the candidates
    assert not torch.equal(bits[:, :, 0], bits[:, :, 1])  # the futures differ
    assert planner.seed == LOOKAHEAD_SEED_OFFSET


@pytest.mark.parametrize(
    ("option", "value", "allowed"),
    [
        ("horizon", 0, "[1, 40]"),
        ("horizon", 41, "[1, 40]"),
        ("samples", 0, "[1, inf)"),
        ("targets", 7, "[1, 6]"),
        ("uploads", 0, "[1, 6]"),
        ("speeds", [25.0], "(0, 20]"),
        ("speeds", 10.0, "a non-empty list of speeds in (0, 20] m/s"),
        ("schedule", "nearest", "'gain'"),
        ("seed", TEACHER_SEED_OFFSET, "[0, 99999999]"),
    ],
)
def test_bad_planner_options_name_the_field(option, value, allowed):
    with pytest.raises(ConfigError, match=rf"policy\.{option}") as err:
        planner_policy(make_env(2, **SMALL), **{option: value})
    assert allowed in str(err.value)


def test_the_planner_needs_its_envs_batch():
    env = make_env(2, **SMALL)
    with pytest.raises(ValueError, match=r"batch \[2\]"):
        planner_policy(env, horizon=2)(env.reset()[:1])


def test_the_gain_scheduler_takes_the_near_packet_over_a_far_staler_one():
    env = make_env(1, n_sensors=2, sensor_positions=[[0.0, 160.0], [200.0, 0.0]],
                   **ALWAYS_ARRIVE, initial_aoi=5.0)  # fmt: skip
    td = step(env, env.reset())  # both hold a packet; AoI 6 each
    td.get(K.AOI)[0, 1] = 8.0  # the far SN is staler: the paper's rule schedules it
    assert greedy_policy(env, 10.0, cruise=True)(td.clone())[K.SCHEDULE].item() == 2
    assert (
        greedy_policy(env, 10.0, cruise=True, schedule="gain")(td.clone())[K.SCHEDULE].item() == 1
    )


def test_the_expected_gain_is_the_aoi_an_upload_takes_off():
    env = make_env(1, n_sensors=2, sensor_positions=[[0.0, 160.0], [100.0, 160.0]])
    gain = UplinkGain(env.config)
    position = torch.tensor([[0.0, 160.0]])
    aoi, sn_age = torch.tensor([[10.0, 10.0]]), torch.tensor([[3.0, 3.0]])
    has = torch.tensor([[True, True]])
    sensors, dc = env.tasks.positions, torch.tensor(env.config.dc_position)
    out = gain(position, aoi, sn_age, has, torch.zeros(1, 2), ~has, sensors, has, dc)
    phy, th = gain.physics, gain.threshold
    p_dc = phy.success_probability(torch.tensor(0.0), th, env.config.tx_power)
    for n, dist in enumerate((0.0, 100.0)):
        p_up = phy.success_probability(torch.tensor(dist), th, env.config.sensor_tx_power)
        assert out[0, n].item() == pytest.approx((p_up * p_dc * (11.0 - 5.0)).item(), rel=1e-5)
    none = gain(position, aoi, sn_age, ~has, torch.zeros(1, 2), ~has, sensors, has, dc)
    assert (none == -math.inf).all()


def test_a_bad_scheduler_names_the_field():
    with pytest.raises(ConfigError, match=r"policy\.schedule.*'target', 'gain'"):
        greedy_policy(make_env(1), schedule="nearest")
