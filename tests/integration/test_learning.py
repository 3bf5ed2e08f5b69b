"""Learning test (``make test-slow``): the make-train budget beats the heuristic and random."""

import pytest
from hydra import compose, initialize_config_dir

from tests.conftest import CONF_DIR
from uav_torchrl.agents.heuristics import greedy_policy, random_policy
from uav_torchrl.training.evaluation import evaluate_policy
from uav_torchrl.training.experiment import Experiment


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # raised inside torch.compile's tracing
def test_cadrl_default_budget_beats_the_aoi_heuristic_and_random(tmp_path):
    # the make-train budget (300k frames, about 2.5 minutes here) with the per-sensor schedule
    # head; the deterministic policy is worse than random until about 130k frames
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["logger=none", "trainer.progress=false"])
    experiment = Experiment(cfg, tmp_path, name="cadrl")
    cost = experiment.run()["metrics"]["cost"]["mean"]
    env, episodes = experiment.eval_env, cfg.trainer.eval_episodes
    for policy in (greedy_policy(env), random_policy(env)):
        env.set_seed(cfg.seed + 1)  # the episodes of the final evaluation
        baseline = evaluate_policy(env, policy, episodes, env.max_episode_steps)
        assert cost < baseline["cost"]["mean"]
