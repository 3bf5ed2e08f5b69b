"""Learning tests (``make test-slow``): a small CADRL budget must beat the random policy."""

import pytest
from hydra import compose, initialize_config_dir

from tests.conftest import CONF_DIR
from uav_torchrl.agents.heuristics import random_policy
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
