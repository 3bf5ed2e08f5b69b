"""Learning tests (``make test-slow``): the make-train budget beats the heuristic and random; the
off-policy baselines that learn the task at their default budget beat random."""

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


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # raised inside torch.compile's tracing
@pytest.mark.parametrize("agent", ["dqn", "mpdqn"])
def test_an_off_policy_baseline_beats_random_at_its_default_budget(tmp_path, agent):
    # `agent=<name>` alone: 200k frames, 50k updates (14-28 minutes each here); the agents and
    # encodings that do not learn the task at this budget (P-DQN, DDPG) are in docs/results.md
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=[f"agent={agent}", "logger=none",
                                           "trainer.progress=false"])  # fmt: skip
    experiment = Experiment(cfg, tmp_path, name=agent)
    cost = experiment.run()["metrics"]["cost"]["mean"]
    env = experiment.eval_env
    env.set_seed(cfg.seed + 1)  # the episodes of the final evaluation
    random = evaluate_policy(env, random_policy(env), cfg.trainer.eval_episodes,
                             env.max_episode_steps)  # fmt: skip
    assert cost < random["cost"]["mean"]


@pytest.mark.slow
def test_a_meta_trained_policy_adapts_to_held_out_tasks(tmp_path):
    # 100 meta-iterations of the default agent=mlcadrl (about 8 minutes here); then the
    # meta-test protocol on 20 held-out tasks x 10 episodes: three inner steps of 5 trajectories
    # lower the deterministic cost, paired over the same episodes (the default budget's
    # meta-policy: -31.4 +- 7.8 at k = 3, docs/results.md)
    from uav_torchrl.training.evaluation import mean_ci

    overrides = ["agent=mlcadrl", "trainer.total_frames=1500000", "trainer.eval_interval=1000",
                 "logger=none", "trainer.progress=false", "compare_baselines=false",
                 "agent.test_tasks.count=20", "trainer.eval_episodes=200"]  # fmt: skip
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=overrides)
    experiment = Experiment(cfg, tmp_path, name="mlcadrl")
    experiment.run()
    experiment.eval_env.set_seed(cfg.seed + 1)
    curve, _ = experiment.agent.meta_test(experiment.eval_env, 3)
    before, after = curve[0]["costs"], curve[-1]["costs"]
    change, half = mean_ci([b - a for a, b in zip(before, after, strict=True)])
    assert change + half < 0, (change, half)
