"""The TorchRL contract of the env: specs, seeding, partial resets, tasks, devices, collectors."""

import pytest
import torch
from torchrl.collectors import Collector
from torchrl.envs.utils import check_env_specs

from tests.conftest import make_env, step
from uav_torchrl.agents.heuristics import greedy_policy, random_policy
from uav_torchrl.envs import TaskSampler, UAVDataCollectionEnv, UAVEnvConfig, make_task
from uav_torchrl.envs import keys as K


@pytest.mark.parametrize(
    ("batch", "cfg"), [(1, {}), (5, {}), (3, {"n_sensors": 4, "max_sensors": 9})]
)
def test_check_env_specs(batch, cfg):
    check_env_specs(make_env(batch, **cfg), seed=0)


def test_action_keys_and_shapes():
    env = make_env(4, n_sensors=3, max_sensors=5)
    assert set(env.action_keys) == {K.MOVE, K.SCHEDULE, K.OFFLOAD}
    td = env.rollout(3)
    assert td[K.MOVE].shape == (4, 3, 2) and td[K.SCHEDULE].shape == (4, 3)
    assert td[K.OBSERVATION].shape == (4, 3, 7 * 5 + 8)
    assert td["next", K.SENSORS].shape == (4, 3, 5, 2)


def test_same_seed_same_rollout_and_other_seed_differs():
    def run(seed):
        env = make_env(6, seed=seed)
        return env.rollout(100, random_policy(env, seed=1), break_when_any_done=False)

    a, b, c = run(11), run(11), run(12)
    assert (a == b).all()
    assert not torch.equal(a["next", K.AOI], c["next", K.AOI])


def test_set_seed_restarts_the_stream():
    env = make_env(4, seed=0)
    policy = random_policy(env, seed=0)
    env.set_seed(3)
    a = env.rollout(20, policy)
    env.set_seed(3)
    policy.module.generator.manual_seed(0)
    assert (env.rollout(20, policy) == a).all()


def test_partial_reset_resets_only_the_masked_envs():
    env = make_env(4, seed=0)
    td = env.reset()
    for _ in range(10):
        td = step(env, td, speed=10.0, turn=0.3, schedule=1, offload=1)
    before = td.clone()
    mask = torch.tensor([[True], [False], [True], [False]])
    td.set("_reset", mask)
    out = env.reset(td)
    keep, reset = torch.tensor([1, 3]), torch.tensor([0, 2])
    assert out[K.T][reset].eq(0).all() and out[K.T][keep].eq(10).all()
    assert out[K.ENERGY][reset].eq(env.config.battery_capacity).all()
    for key in (K.POSITION, K.ENERGY, K.AOI, K.UAV_AGE, K.OBSERVATION):
        torch.testing.assert_close(out[key][keep], before[key][keep])
    assert out[K.INFO_ENERGY][reset].eq(0).all()
    nxt = step(env, out, speed=10.0)
    assert nxt[K.T].squeeze(-1).tolist() == [1, 11, 1, 11]


def test_rollout_auto_resets_finished_envs():
    env = make_env(2, horizon=5)
    td = env.rollout(12, break_when_any_done=False)
    assert td[K.T][0, :, 0].tolist() == [0, 1, 2, 3, 4, 0, 1, 2, 3, 4, 0, 1]


def test_tasks_per_batch_element_take_effect_at_reset():
    cfg = UAVEnvConfig(n_sensors=5, max_sensors=8)
    env = UAVDataCollectionEnv(cfg, batch_size=[3], seed=0)
    tasks = TaskSampler(cfg, n_min=2, n_max=8, seed=1).sample(3)
    td = env.reset()
    env.set_tasks(tasks)
    assert env.tasks.mask.sum(-1).eq(5).all()  # pending until reset
    td = env.reset()
    torch.testing.assert_close(td[K.SENSORS], tasks.positions)
    assert torch.equal(td[K.SENSOR_MASK], tasks.mask)
    assert torch.equal(td[K.SCHEDULE_MASK][:, 1:], tasks.mask)
    one = make_task(torch.tensor([[10.0, 10.0]]), cfg, sample_rate=1000.0)
    env.set_tasks(one.unsqueeze(0), env_ids=[1])
    td = step(env, env.reset())
    assert td[K.SENSOR_MASK][1].sum() == 1 and td[K.SN_HAS_PACKET][1, 0]
    assert torch.equal(td[K.SENSOR_MASK][[0, 2]], tasks.mask[[0, 2]])


def test_task_sampler_ranges():
    cfg = UAVEnvConfig(n_sensors=10, max_sensors=12)
    tasks = TaskSampler(cfg, n_min=3, n_max=12, sample_rate_range=(0.05, 0.5), seed=0).sample(500)
    counts = tasks.mask.sum(-1)
    assert counts.min() == 3 and counts.max() == 12
    assert (tasks.positions[tasks.mask] >= 0).all() and (tasks.positions <= 200).all()
    assert (tasks.positions[~tasks.mask] == 0).all()
    assert tasks.sample_rate.min() >= 0.05 and tasks.sample_rate.max() <= 0.5
    with pytest.raises(ValueError, match="n_max=13"):
        TaskSampler(cfg, n_min=1, n_max=13)


def test_bad_tasks_are_errors():
    cfg = UAVEnvConfig(n_sensors=2, max_sensors=3)
    env = UAVDataCollectionEnv(cfg, batch_size=[2])
    tasks = TaskSampler(cfg, 1, 3).sample(2)
    with pytest.raises(ValueError, match=r"tasks.positions must be \[1, 3, 2\]"):
        env.set_tasks(tasks, env_ids=[0])
    tasks.positions[0, 0] = torch.tensor([250.0, 0.0])
    with pytest.raises(ValueError, match="area_size"):
        env.set_tasks(tasks)


def test_default_task_follows_task_seed():
    a, b = make_env(1, task_seed=1), make_env(1, task_seed=2)
    assert not torch.equal(a.tasks.positions, b.tasks.positions)
    torch.testing.assert_close(make_env(1, task_seed=1).tasks.positions, a.tasks.positions)


def test_policies_run_in_a_torchrl_collector():
    env = make_env(8)
    collector = Collector(
        env,
        greedy_policy(env),
        frames_per_batch=8 * 50,
        total_frames=8 * 100,
        auto_register_policy_transforms=False,
    )
    batches = [b for b in collector]
    collector.shutdown()
    assert len(batches) == 2 and batches[0].shape == (8, 50)
    assert batches[1]["next", K.T][:, -1].eq(100).all()


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_rollout_matches_specs():
    env = UAVDataCollectionEnv(batch_size=[16], seed=0, device="cuda")
    check_env_specs(env)
    td = env.rollout(100, greedy_policy(env), break_when_any_done=False)
    assert td.device.type == "cuda" and td["next", K.DONE][:, -1].all()


def test_actions_of_other_dtypes_and_shapes_are_accepted():
    env = make_env(3)
    td = env.reset()
    td.set(K.MOVE, torch.tensor([[10.0, 0.1]] * 3, dtype=torch.float64))
    td.set(K.SCHEDULE, torch.tensor([[1], [2], [0]], dtype=torch.int32))
    td.set(K.OFFLOAD, torch.tensor([1, 0, 1], dtype=torch.int32))
    nxt = env.step(td)["next"]
    assert nxt[K.POSITION].dtype == torch.float32 and nxt[K.SPEED].eq(10.0).all()
    assert env.full_observation_spec.is_in(nxt.select(*env.full_observation_spec.keys(True, True)))


def test_rollout_with_a_differentiable_policy_outside_no_grad():
    from uav_torchrl.modules import make_actor

    env = make_env(2, n_sensors=3)
    actor = make_actor(env.full_action_spec_unbatched, env.config.observation_dim,
                       trunk_cells=(16,))  # fmt: skip
    td = env.rollout(5, actor)
    assert td["next", K.POSITION].requires_grad is False and td.batch_size == (2, 5)
