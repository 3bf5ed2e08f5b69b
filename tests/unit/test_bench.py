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
        "sample_vectorized_s": 0.4, "sample_per_task_s": 3.0, "inner_s": 0.1, "outer_s": 2.5,
        "critic_s": 0.7, "iteration_second_order_s": 3.5, "iteration_first_order_s": 1.0,
        "forward_backward_s": 0.12, "passes_second_order": 12.0, "passes_first_order": 6.0,
        "vectorized_speedup": 7.5, "floor_s": 1.44, "floor_ratio": 2.43,
        "floor_ratio_math": 1.4, "first_order_speedup": 3.5,
    }  # fmt: skip
    text = meta.markdown(results, "python -m uav_torchrl.bench meta", "a machine")
    assert "vectorised sampling >= 5x per task: **met** (7.5x)" in text
    assert "second order within 1.5x of passes x forward_backward: **NOT met** (2.43x" in text
    assert "second order under 6 s: **met**" in text
    assert "first order >= 3x faster than second order: **met** (3.50x)" in text
    path = tmp_path / "b.md"
    write_section(path, text, "meta", "MLCADRL meta-iteration")
    write_section(path, text.replace("a machine", "another"), "meta", "MLCADRL meta-iteration")
    assert path.read_text().count("<!-- bench:meta:start -->") == 1
    assert "another" in path.read_text() and "a machine" not in path.read_text()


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
    assert all(value >= 0 for value in [*parts.values(), *timed.values()])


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
    }
    results = {"load_start": "1.00 1.00 1.00", "load_end": "1.00 1.00 1.00", "frames": 50000,
               "repeats": 3, "cartpole": cartpole,
               "parts": parts, "floor": {**parts, "store": 0.0}, "uav": {"dqn": uav},
               "uav_frames": 20000}  # fmt: skip
    text = offpolicy.markdown(results, "python -m uav_torchrl.bench offpolicy", "a machine")
    assert (
        "Ours / SB3: **1.09x** (met" in text and "| `dqn` | 500 | 10 | 200,000 | 6.7 min |" in text
    )
    results["cartpole"]["sb3_median"] = 800.0
    assert "(NOT met" in offpolicy.markdown(results, "cmd", "a machine")
    write_section(tmp_path / "b.md", text, "offpolicy", "Off-policy training speed")
    assert "<!-- bench:offpolicy:start -->" in (tmp_path / "b.md").read_text()
