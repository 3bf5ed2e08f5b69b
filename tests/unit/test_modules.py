"""Actor and critic: spec-driven heads, masking, log-probs, deterministic mode, the joint head."""

import math

import pytest
import torch
import torch.distributions as D
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, MultiCategorical, OneHot, Unbounded
from torchrl.envs import GymEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type

from tests.conftest import make_env
from uav_torchrl.agents.cadrl import CADRL
from uav_torchrl.agents.heuristics import random_policy
from uav_torchrl.envs import UAVDataCollectionEnv, UAVEnvConfig
from uav_torchrl.envs import keys as K
from uav_torchrl.envs.dynamics import observation_layout
from uav_torchrl.modules import (
    JointCategorical,
    PolicyNetwork,
    SensorScorer,
    make_actor,
    make_critic,
)
from uav_torchrl.objectives import TRPOLoss

HEADS = ["factorized", "joint"]
N_REAL = 3  # n_sensors; max_sensors = 5 pads two


def uav_actor(env, **kwargs):
    return make_actor(env.full_action_spec, env.config.observation_dim, trunk_cells=(16,), **kwargs)


def policy_network(actor) -> PolicyNetwork:
    return next(m for m in actor.modules() if isinstance(m, PolicyNetwork))


def favour_padded_sensors(actor, discrete_head: str) -> None:
    """Large logits for the padded SNs 4 and 5: only the mask keeps them out."""
    net = policy_network(actor)
    with torch.no_grad():
        if discrete_head == "factorized":
            net.outputs["schedule"].bias[N_REAL + 1 :] = 10.0
        else:  # flat index k = schedule * 2 + offload
            net.outputs["discrete"].bias[2 * (N_REAL + 1) :] = 10.0


@pytest.mark.parametrize("continuous", ["tanh_normal", "normal"])
@pytest.mark.parametrize("discrete_head", HEADS)
def test_rollout_stays_in_spec_and_never_schedules_padding(discrete_head, continuous):
    torch.manual_seed(0)
    env = make_env(4, n_sensors=N_REAL, max_sensors=5)
    actor = uav_actor(env, discrete_head=discrete_head, continuous=continuous)
    favour_padded_sensors(actor, discrete_head)
    with torch.no_grad():
        td = env.rollout(5, actor, break_when_any_done=False)
    assert td.shape == (4, 5)
    actions = td.select(*env.action_keys)
    if continuous == "tanh_normal":  # a Normal's samples leave the box; the env clips them
        assert all(env.full_action_spec.is_in(actions[:, t]) for t in range(5))
    assert td[K.SCHEDULE].max() <= N_REAL
    assert td[K.OFFLOAD].unique().tolist() == [0, 1]


@pytest.mark.parametrize("discrete_head", HEADS)
def test_log_prob_keys_sum_to_the_recomputed_log_prob(discrete_head):
    torch.manual_seed(1)
    env = make_env(4, n_sensors=N_REAL, max_sensors=5)
    actor = uav_actor(env, discrete_head=discrete_head)
    with torch.no_grad():
        td = env.rollout(5, actor, break_when_any_done=False)
        keys = actor.log_prob_keys
        assert keys == [("action", f"{leaf}_log_prob") for leaf in ("move", "schedule", "offload")]
        dist = actor.get_dist(td.select(*actor.in_keys, strict=False))
        recomputed = dist.log_prob(td)
        stored = sum(td.get(k) for k in keys)
        torch.testing.assert_close(sum(recomputed.get(k) for k in keys), stored, atol=1e-4, rtol=0)
        if discrete_head == "joint":  # the chain-rule split sums to the pair's log-prob
            pair = torch.stack([td[K.SCHEDULE], td[K.OFFLOAD]], -1)
            joint = dist.dists[("action", "discrete")].log_prob(pair)
            discrete = td["action", "schedule_log_prob"] + td["action", "offload_log_prob"]
            torch.testing.assert_close(discrete, joint)


@pytest.mark.parametrize("discrete_head", HEADS)
def test_deterministic_mode_is_reproducible_and_the_mode(discrete_head):
    torch.manual_seed(2)
    env = make_env(4, n_sensors=N_REAL, max_sensors=5)
    actor = uav_actor(env, discrete_head=discrete_head)
    favour_padded_sensors(actor, discrete_head)
    td = env.reset()
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        first, second = actor(td.clone()), actor(td.clone())
    for key in env.action_keys:
        torch.testing.assert_close(first[key], second[key])
    move = first["params", "move"]
    low, high = (
        env.full_action_spec[K.MOVE].space.low[0],
        env.full_action_spec[K.MOVE].space.high[0],
    )
    mid, half = (low + high) / 2, (high - low) / 2
    torch.testing.assert_close(first[K.MOVE], mid + half * torch.tanh(move["loc"]))
    assert (first[K.SCHEDULE] <= N_REAL).all()  # the most likely *allowed* SN


def test_joint_categorical_against_the_factorized_product():
    torch.manual_seed(3)
    a, b = torch.randn(5, 4), torch.randn(5, 2)  # independent heads: logits a[s] + b[o]
    joint = JointCategorical((a[:, :, None] + b[:, None, :]).flatten(-2), sizes=(4, 2))
    value = torch.stack([torch.randint(0, 4, (5,)), torch.randint(0, 2, (5,))], -1)
    sa, sb = D.Categorical(logits=a), D.Categorical(logits=b)
    chain = joint.chain_log_prob(value)
    torch.testing.assert_close(chain[:, 0], sa.log_prob(value[:, 0]))
    torch.testing.assert_close(chain[:, 1], sb.log_prob(value[:, 1]))
    torch.testing.assert_close(chain.sum(-1), joint.log_prob(value))
    torch.testing.assert_close(joint.entropy(), sa.entropy() + sb.entropy())
    assert joint.ravel(torch.tensor([2, 1])).item() == 5  # schedule * 2 + offload
    assert torch.equal(joint.unravel(joint.ravel(value)), value)
    assert joint.sample((3,)).shape == (3, 5, 2)
    assert torch.equal(joint.mode, torch.stack([a.argmax(-1), b.argmax(-1)], -1))


def test_joint_categorical_mask_and_kl():
    torch.manual_seed(4)
    mask = torch.tensor([True, True, False, False, True, True])  # pairs of schedule 1 excluded
    p = JointCategorical(torch.randn(6), sizes=(3, 2), mask=mask)
    q = JointCategorical(torch.randn(6), sizes=(3, 2), mask=mask)
    assert (p.sample((500,))[:, 0] != 1).all()
    kl = D.kl_divergence(p, q)
    expected = (p.flat.probs[mask] * (p.flat.logits[mask] - q.flat.logits[mask])).sum()
    torch.testing.assert_close(kl, expected)
    assert D.kl_divergence(p, p).item() == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize(
    "spec",
    [Categorical(2), OneHot(2, dtype=torch.int64), Bounded(-2.0, 2.0, shape=(1,))],
    ids=["categorical", "one_hot", "bounded"],
)
def test_single_leaf_specs(spec):
    torch.manual_seed(5)
    actor = make_actor(spec, 3, trunk_cells=(8,))
    td = actor(TensorDict({"observation": torch.randn(16, 3)}, batch_size=[16]))
    assert spec.is_in(td["action"][0]) and actor.log_prob_keys == ["action_log_prob"]
    dist = actor.get_dist(td.select("observation"))
    lp = dist.log_prob(td)["action_log_prob"]
    torch.testing.assert_close(lp, td["action_log_prob"], atol=1e-4, rtol=0)


@pytest.mark.parametrize("name", ["CartPole-v1", "Pendulum-v1"])
def test_gym_rollouts(name):
    env = GymEnv(name)
    env.set_seed(0)
    torch.manual_seed(0)
    actor = make_actor(env.action_spec, env.observation_spec["observation"].shape[-1])
    td = env.rollout(10, actor)
    assert all(env.action_spec.is_in(a) for a in td["action"])


@pytest.mark.parametrize("scale", ["param", "state"])
def test_scale_parametrisations_start_at_init_scale(scale):
    spec = Bounded(-2.0, 2.0, shape=(1,))
    actor = make_actor(spec, 3, trunk_cells=(8,), scale=scale, init_scale=0.5, continuous="normal")
    td = actor(TensorDict({"observation": torch.randn(4, 3)}, batch_size=[4]))
    # "normal" is in the box's units: half-width 2
    torch.testing.assert_close(
        td["params", "action", "scale"], torch.full((4, 1), 1.0), atol=0.02, rtol=0
    )
    torch.testing.assert_close(td["params", "action", "loc"], torch.zeros(4, 1), atol=0.1, rtol=0)
    has_param = any("log_scale" in name for name, _ in actor.named_parameters())
    assert has_param == (scale == "param")


def test_rejects_unsupported_specs_and_options():
    with pytest.raises(TypeError, match="unsupported"):
        make_actor(MultiCategorical([2, 3]), 3)
    with pytest.raises(TypeError, match="unsupported"):
        make_actor(Unbounded(shape=(2,)), 3)
    with pytest.raises(ValueError, match="discrete_head"):
        make_actor(Categorical(2), 3, discrete_head="product")
    spec = Composite(action=Composite(schedule=OneHot(3), offload=OneHot(2)))
    with pytest.raises(TypeError, match="OneHot"):
        make_actor(spec, 3, discrete_head="joint")


def test_critic_reads_observation_and_writes_state_value():
    critic = make_critic(7, cells=(8, 8))
    td = critic(TensorDict({"observation": torch.randn(5, 7)}, batch_size=[5]))
    assert td["state_value"].shape == (5, 1)
    assert critic.in_keys == ["observation"] and critic.out_keys == ["state_value"]
    assert sum(p.numel() for p in critic.parameters()) == 7 * 8 + 8 + 8 * 8 + 8 + 8 + 1


def test_paper_architecture_by_default():
    env = make_env(1, n_sensors=N_REAL, max_sensors=5)
    actor = make_actor(env.full_action_spec, env.config.observation_dim)
    net = policy_network(actor)
    widths = [m.out_features for m in net.trunk if isinstance(m, torch.nn.Linear)]
    assert widths == [256, 256, 256]
    assert isinstance(net.trunk[1], torch.nn.ReLU)
    assert math.isclose(net.outputs["move"].log_scale.exp().mean().item(), 1.0)


def test_sensor_scorer_is_shared_by_the_sensors():
    # permuting the sensors in the observation permutes their scores: one rule for all sensors
    n = 6
    env = UAVDataCollectionEnv(UAVEnvConfig(n_sensors=n, sample_rate=0.5), batch_size=[8], seed=0)
    obs = env.rollout(10, random_policy(env))["next", "observation"].reshape(-1, 7 * n + 8)
    perm = torch.tensor([3, 0, 5, 1, 4, 2])
    permuted = obs.clone()
    for s in observation_layout(n).values():
        if s.stop - s.start == n:
            permuted[:, s] = obs[:, s][:, perm]
        elif s.stop - s.start == n + 1:  # DC first, then the sensors
            permuted[:, s.start + 1 : s.stop] = obs[:, s.start + 1 : s.stop][:, perm]
    torch.manual_seed(0)
    scorer = SensorScorer(n, cells=(16,))
    with torch.no_grad():
        scorer.score.weight.normal_()
        torch.testing.assert_close(scorer(permuted), scorer(obs)[:, perm])
        assert scorer(obs).std() > 0
        sensors = obs[..., scorer.sensor_index]  # the MLP on the concatenated input
        shared = obs[..., scorer.shared_index].unsqueeze(-2).expand(*sensors.shape[:-1], -1)
        concatenated = scorer.score(scorer.trunk(torch.cat([sensors, shared], -1))).squeeze(-1)
        torch.testing.assert_close(scorer(obs), concatenated)  # the split first layer


def test_per_sensor_schedule_head_adds_the_scores_to_the_linear_logits():
    env = UAVDataCollectionEnv(UAVEnvConfig(n_sensors=4), batch_size=[3], seed=0)
    agent = CADRL(env, TRPOLoss, actor={"schedule_head": "per_sensor"})
    td = env.reset()
    net = agent.actor.module[0].module[0].module  # PolicyNetwork
    features = net.trunk(td["observation"])
    linear = net.outputs["schedule"](features)
    scores = net.scorers["schedule"](td["observation"])
    out = agent.actor(td)
    expected = torch.cat([linear[:, :1], linear[:, 1:] + scores], -1)
    torch.testing.assert_close(out["params", "schedule", "logits"], expected)
    with pytest.raises(
        ValueError, match=r"actor.schedule_head='mlp' is unknown: allowed one of \['auto', 'linear'"
    ):
        CADRL(env, TRPOLoss, actor={"schedule_head": "mlp"})
    with pytest.raises(ValueError, match="discrete_head='factorized'"):
        CADRL(env, TRPOLoss,
              actor={"schedule_head": "per_sensor", "discrete_head": "joint"})  # fmt: skip
