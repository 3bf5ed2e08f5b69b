"""The episode plot: its events are read off the rollout correctly, and the entry point draws
a heuristic's or a checkpoint's episode."""

import torch
from hydra import compose, initialize_config_dir

from tests.conftest import CONF_DIR, RELIABLE, make_env
from uav_torchrl.agents.heuristics import greedy_policy
from uav_torchrl.plot_episode import episode_events, run


def composed(*overrides):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("plot_episode", overrides=list(overrides))


def test_events_follow_the_rollout():
    env = make_env(1, n_sensors=3, max_sensors=5, horizon=30, **RELIABLE)
    td = env.rollout(30, greedy_policy(env), break_when_any_done=False)[0]
    events = episode_events(td)
    assert events["path"].shape == (31, 2) and events["aoi"].shape == (30, 3)
    assert events["sensors"].shape == (3, 2)
    torch.testing.assert_close(events["path"][0], torch.tensor(env.config.dc_position))
    # a delivery is exactly a slot whose offload succeeded for that SN: its AoI did not grow
    grew = events["aoi"][1:] == events["aoi"][:-1] + 1
    assert (events["delivered"][1:] == ~grew).all()
    assert events["delivered"].any()  # the reliable channel delivers within 30 slots
    assert (events["offload"][events["delivered"].any(-1)] == 1).all()


def test_the_entry_point_draws_a_heuristic_and_a_checkpoint(tmp_path):
    from tests.integration.test_train import run as train

    out = run(composed("policy=greedy_tuned", "env.n_sensors=5", f"out={tmp_path}/g.png"),
              "greedy_tuned", tmp_path, [])  # fmt: skip
    assert out.read_bytes()[:4] == b"\x89PNG" and out.with_suffix(".pdf").exists()
    train(tmp_path, "trainer.total_frames=1000").run()
    out = run(composed(f"checkpoint={tmp_path / 'run'}", f"out={tmp_path}/c.png"), "greedy",
              tmp_path, ["env.sample_rate=0.3"])  # fmt: skip
    assert out.read_bytes()[:4] == b"\x89PNG"
