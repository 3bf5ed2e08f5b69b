"""Learning tests (``make test-slow``): a smoke budget beats random, 300k frames the heuristic."""

import pytest
from hydra import compose, initialize_config_dir

from tests.conftest import CONF_DIR
from uav_torchrl.agents.heuristics import greedy_policy, random_policy
from uav_torchrl.training.evaluation import evaluate_policy
from uav_torchrl.training.experiment import Experiment


@pytest.mark.slow
def test_cadrl_smoke_budget_beats_random(tmp_path):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["trainer=smoke", "trainer.total_frames=40000",
                                           "trainer.eval_episodes=20", "logger=none"])  # fmt: skip
    experiment = Experiment(cfg, tmp_path, name="cadrl")
    report = experiment.run()
    env = experiment.eval_env
    env.set_seed(cfg.seed + 1)
    rand = evaluate_policy(env, random_policy(env), 20, env.max_episode_steps)
    assert report["metrics"]["cost"]["mean"] < rand["cost"]["mean"]


@pytest.mark.slow
def test_cadrl_default_budget_beats_the_aoi_heuristic(tmp_path):
    # the make-train budget (300k frames, about 4 minutes here) with the per-sensor schedule head
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["logger=none", "trainer.progress=false"])
    experiment = Experiment(cfg, tmp_path, name="cadrl")
    report = experiment.run()
    env = experiment.eval_env
    env.set_seed(cfg.seed + 1)  # the episodes of the final evaluation
    greedy = evaluate_policy(env, greedy_policy(env), cfg.trainer.eval_episodes,
                             env.max_episode_steps)  # fmt: skip
    assert report["metrics"]["cost"]["mean"] < greedy["cost"]["mean"]
