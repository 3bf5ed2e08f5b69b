"""The fused C++ slot (``kernel="cpp"``) against the tensor reference (``kernel="torch"``)."""

import pytest
import torch

from uav_torchrl.agents.heuristics import greedy_policy, random_policy
from uav_torchrl.envs import TaskSampler, UAVDataCollectionEnv, UAVEnvConfig
from uav_torchrl.envs import keys as K


def rollouts(cfg: UAVEnvConfig, policy_fn, batch: int, steps: int, tasks=None):
    out = []
    for kernel in ("torch", "cpp"):
        env = UAVDataCollectionEnv(cfg, batch_size=[batch], seed=3, kernel=kernel)
        if tasks is not None:
            env.set_tasks(tasks)
        out.append(env.rollout(steps, policy_fn(env), break_when_any_done=False))
    return out


def assert_same(ref, fast):
    assert set(ref.keys(True, True)) == set(fast.keys(True, True))
    for key in ref.keys(True, True):
        a, b = ref.get(key), fast.get(key)
        assert a.dtype == b.dtype and a.shape == b.shape, key
        if a.dtype.is_floating_point:
            torch.testing.assert_close(b, a, rtol=1e-5, atol=1e-3, msg=f"{key}")
        else:
            assert torch.equal(a, b), key


@pytest.mark.parametrize("policy", ["random", "greedy"])
def test_cpp_kernel_matches_the_reference_over_whole_episodes(policy):
    # random actions cover restoring mode, failed links and every schedule value; the heuristic
    # covers uploads and deliveries
    fn = {"random": lambda env: random_policy(env, seed=5), "greedy": greedy_policy}[policy]
    ref, fast = rollouts(UAVEnvConfig(), fn, batch=32, steps=100)
    delivered = ref["next", K.AOI] < ref[K.AOI]
    assert ref["next", K.INFO_RESTORING].any() and delivered.any()
    assert_same(ref, fast)


def test_cpp_kernel_matches_with_padded_heterogeneous_tasks():
    cfg = UAVEnvConfig(n_sensors=6, max_sensors=9, sample_rate=0.5)
    tasks = TaskSampler(cfg, 2, 9, sample_rate_range=(0.05, 0.9), seed=1).sample(16)
    ref, fast = rollouts(cfg, lambda env: random_policy(env, seed=2), 16, 100, tasks)
    assert_same(ref, fast)


def test_cpp_kernel_rejects_other_devices_and_unknown_kernels():
    with pytest.raises(ValueError, match="kernel='cpp' runs on the CPU only"):
        UAVDataCollectionEnv(batch_size=[1], kernel="cpp", device="meta")
    with pytest.raises(ValueError, match="kernel='fast' is not allowed: use 'torch', 'cpp' or"):
        UAVDataCollectionEnv(batch_size=[1], kernel="fast")


def test_auto_kernel_is_cpp_on_the_cpu_and_torch_elsewhere():
    assert UAVDataCollectionEnv(batch_size=[1], kernel="auto").kernel == "cpp"
    if torch.cuda.is_available():
        assert UAVDataCollectionEnv(batch_size=[1], kernel="auto", device="cuda").kernel == "torch"
