"""The numpy baseline of the benchmark is the torch env's slot; the CLI writes its table."""

import math

import numpy as np

from tests.conftest import ALWAYS_ARRIVE, RELIABLE, make_env, step
from uav_torchrl.bench.__main__ import END, START, main, write_section
from uav_torchrl.bench.numpy_env import NumpyUAVEnv
from uav_torchrl.envs import keys as K

SCRIPT = [  # (speed, turn, schedule, offload)
    (10.0, 0.5, 1, 0),
    (20.0, -0.3, 2, 1),
    (5.0, 1.2, 0, 1),
    (25.0, -2.0, 3, 0),
    (0.0, 0.0, 1, 1),
    (15.0, math.pi / 3, 2, 0),
    (20.0, 0.0, 0, 0),
    (12.0, -0.7, 3, 1),
]


def test_numpy_baseline_matches_the_torch_env_on_scripted_slots():
    cfg = dict(
        n_sensors=3,
        sensor_positions=[[0.0, 160.0], [30.0, 150.0], [60.0, 120.0]],
        solar_prob=1.0,
        initial_energy=1200.0,
        energy_resume=1150.0,
        **ALWAYS_ARRIVE,
        **RELIABLE,
    )
    env = make_env(1, **cfg)
    ref = NumpyUAVEnv(env.config, np.array(cfg["sensor_positions"]))
    td, obs = env.reset(), ref.reset()
    np.testing.assert_allclose(td[K.OBSERVATION][0].numpy(), obs, atol=1e-6)
    restoring = []
    for speed, turn, schedule, offload in SCRIPT * 3:  # the battery runs low: restoring too
        td = step(env, td, speed=speed, turn=turn, schedule=schedule, offload=offload)
        obs, reward, _ = ref.step(np.array([speed, turn]), schedule, offload)
        np.testing.assert_allclose(td[K.OBSERVATION][0].numpy(), obs, rtol=1e-5, atol=1e-5)
        assert abs(td[K.REWARD].item() - reward) <= 1e-5 * max(1.0, abs(reward))
        restoring.append(td[K.INFO_RESTORING].item())
    assert any(restoring) and not all(restoring)


def test_bench_cli_updates_only_its_section(tmp_path, capsys):
    doc = tmp_path / "bench.md"
    doc.write_text(f"# Benchmarks\n\nintro\n\n{START}\nold\n{END}\n\n## TRPO\nkept\n")
    main(["env", "--batch-sizes", "1", "4", "--seconds", "0.01", "--write", str(doc)])
    text = doc.read_text()
    assert "old" not in text and "intro" in text and "## TRPO\nkept" in text
    assert "| 4 |" in text and "`kernel=cpp`" in text and "`kernel=torch`" in text
    assert "Numpy single env" in text and "Target at B" not in text
    assert "env-steps/s" in capsys.readouterr().out
    write_section(tmp_path / "new.md", f"{START}\nx\n{END}")
    assert "## Env throughput" in (tmp_path / "new.md").read_text()


def test_meta_benchmark_section_says_which_targets_are_met(tmp_path):
    from uav_torchrl.bench import meta

    results = {
        "sample_vectorized_s": 0.4, "sample_floor_s": 0.2, "sample_per_task_s": 3.0,
        "inner_s": 0.1, "inner_floor_s": 0.12, "inner_passes": 1.0, "outer_s": 2.5,
        "outer_math_s": 1.8, "outer_floor_s": 1.2, "outer_passes": 10.0, "critic_s": 0.7,
        "critic_floor_s": 0.6, "iteration_second_order_s": 3.5, "iteration_first_order_s": 1.0,
        "iteration_second_order_passes_time": 29.2, "iteration_first_order_passes_time": 8.3,
        "forward_backward_s": 0.12, "passes_second_order": 12.0, "passes_first_order": 6.0,
        "vectorized_speedup": 7.5, "first_order_speedup": 3.5,
    }  # fmt: skip
    text = meta.markdown(results, "python -m uav_torchrl.bench meta", "a machine")
    assert "vectorised sampling >= 5x per task: **met** (7.5x" in text
    assert "second order within 18 passes' time: **NOT met** (3.50 s = 29.2 passes" in text
    assert "first order >= 2x faster than second order: **met** (3.50x" in text
    assert "| sampling a phase (one batched env, one vmap-ed call a step) | 0.400 s |" in text
    assert "| 2.00x |" in text  # sampling against its floor
    path = tmp_path / "b.md"
    write_section(path, text, "meta", "MLCADRL meta-iteration")
    write_section(path, text.replace("a machine", "another"), "meta", "MLCADRL meta-iteration")
    assert path.read_text().count("<!-- bench:meta:start -->") == 1
    assert "another" in path.read_text() and "a machine" not in path.read_text()


def test_the_collection_floor_steps_the_env_as_env_step_does():
    """The floor of ``bench train`` runs the same slot: the same actions from the same random
    state give the same observations and rewards as ``env.step``."""
    import torch

    from uav_torchrl.bench import floors
    from uav_torchrl.envs import UAVDataCollectionEnv, UAVEnvConfig

    config = UAVEnvConfig(n_sensors=4, horizon=6)
    env = UAVDataCollectionEnv(config, batch_size=[3], seed=5, kernel="cpp")
    twin = UAVDataCollectionEnv(config, batch_size=[3], seed=5, kernel="cpp")
    td, _ = env.reset(), twin.reset()
    torch.manual_seed(0)
    actions = [env.full_action_spec.rand() for _ in range(8)]
    script = iter((a[K.MOVE], a[K.SCHEDULE].reshape(-1, 1), a[K.OFFLOAD].reshape(-1, 1))
                  for a in actions)  # fmt: skip
    floor = floors.slot_loop(twin, lambda observation, mask: next(script), 8)
    for t, action in enumerate(actions):
        td = env.step(td.update(action))
        nxt = td.get("next")
        assert torch.equal(floor["observation"][:, t], nxt.get(K.OBSERVATION)), t
        assert torch.equal(floor["reward"][:, t], nxt.get(K.REWARD)), t
        td = env.reset() if nxt.get(K.DONE).all() else nxt


def test_bench_train_times_every_part_beside_its_floor(tmp_path):
    from uav_torchrl.bench import train

    doc = tmp_path / "bench.md"
    main(["train", "--settings", "smoke", "--repeats", "1", "--no-meta", "--write", str(doc)])
    text = doc.read_text()
    for part in train.PARTS:
        assert f"| {part} |" in text, part
    assert "trainer=smoke" in text and "<!-- bench:train:start -->" in text


def test_the_offpolicy_floor_is_the_same_dqn_loss_and_its_parts_are_timed():
    import torch

    from uav_torchrl.bench import offpolicy

    parts, agent = offpolicy.ours_parts(repeats=1, batches=1)
    floor = offpolicy._Floor(agent, offpolicy._config(offpolicy.CARTPOLE))
    rows = torch.arange(64)
    sample = agent.buffer[rows]
    ours = agent.loss(sample)["loss"]  # DQNLoss, the Zoo's settings (no double DQN, Huber)
    torch.testing.assert_close(floor.forward(rows), ours)
    timed = offpolicy.floor_parts(agent, repeats=1)
    assert set(parts) == set(timed) == set(offpolicy.PARTS)
    # backward is (forward and backward) less forward: under load, either can be the slower
    assert all(value >= 0 for key, value in [*parts.items(), *timed.items()] if key != "backward")
    assert parts["forward"] + parts["backward"] > 0 and timed["forward"] + timed["backward"] > 0


def test_the_offpolicy_section_says_whether_ours_is_at_least_sb3(tmp_path):
    from uav_torchrl.bench import offpolicy

    parts = dict.fromkeys(offpolicy.PARTS, 0.1)
    uav = {
        "frames_per_s": 500.0,
        "cpu_frames_per_s": 600.0,
        "warmup_s": 10.0,
        "default_s": 400.0,
        "default_cpu_s": 300.0,
        "default_frames": 200000,
    }
    cartpole = {
        "ours": [700.0, 720.0, 710.0],
        "sb3": [650.0] * 3,
        "ours_median": 710.0,
        "sb3_median": 650.0,
        "ours_cpu": [800.0] * 3,
        "sb3_cpu": [700.0] * 3,
        "ours_cpu_median": 800.0,
        "sb3_cpu_median": 700.0,
        "before": [500.0] * 3,
        "before_median": 500.0,
        "before_cpu": [510.0] * 3,
        "before_cpu_median": 510.0,
    }
    results = {"load_start": "1.00 1.00 1.00", "load_end": "1.00 1.00 1.00", "frames": 50000,
               "repeats": 3, "cartpole": cartpole,
               "parts": parts, "floor": {**parts, "store": 0.0}, "uav": {"dqn": uav},
               "uav_frames": 20000}  # fmt: skip
    text = offpolicy.markdown(results, "python -m uav_torchrl.bench offpolicy", "a machine")
    assert (
        "Ours / SB3: **1.09x** by the wall clock (met" in text
        and "| `dqn` | 500 | 600 | 10 | 200,000 | 6.7 min | 5.0 min |" in text
        and "| 500 | 500, 500, 500 | 510 |" in text
    )
    results["cartpole"]["sb3_median"] = 800.0
    assert "(NOT met" in offpolicy.markdown(results, "cmd", "a machine")
    write_section(tmp_path / "b.md", text, "offpolicy", "Off-policy training speed")
    assert "<!-- bench:offpolicy:start -->" in (tmp_path / "b.md").read_text()
