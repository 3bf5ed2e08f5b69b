"""The heuristic warm start (``agent=cadrl_warm``): the cloned actor acts like the heuristic, its
demonstrations count in the run's frames and are logged at them, a resumed run does not replay
them, and bad options name their field."""

import pytest
import torch

from tests.conftest import make_env
from tests.integration.test_train import NETS, composed
from uav_torchrl.agents.heuristics import greedy_policy, random_policy
from uav_torchrl.agents.planner import LOOKAHEAD_SEED_OFFSET, TEACHER_SEED_OFFSET
from uav_torchrl.agents.warm_start import HeuristicWarmStart, discounted_returns
from uav_torchrl.errors import ConfigError
from uav_torchrl.modules import make_critic
from uav_torchrl.training.evaluation import evaluate_episodes
from uav_torchrl.training.experiment import Experiment
from uav_torchrl.training.logging import read_rows

WARM = ["agent=cadrl_warm", *NETS, "env.n_sensors=5", "logger=none",
        "agent.warm_start.episodes=20", "agent.warm_start.epochs=2"]  # fmt: skip


def test_discounted_returns_of_whole_episodes():
    reward = torch.tensor([[1.0, 2.0, 3.0]]).unsqueeze(-1)
    expected = torch.tensor([[1 + 0.5 * 2 + 0.25 * 3, 2 + 0.5 * 3, 3.0]]).unsqueeze(-1)
    torch.testing.assert_close(discounted_returns(reward, 0.5), expected)


def test_the_cloned_actor_acts_like_the_heuristic():
    torch.manual_seed(0)
    env = make_env(16, seed=0, n_sensors=4, horizon=40)
    cfg = composed("agent=cadrl_warm", "env.n_sensors=4", "env.horizon=40")
    from uav_torchrl.components import make_agent

    fresh = make_agent(cfg.agent, env=env, device="cpu", warm_start=None)
    warm = HeuristicWarmStart({"speed": 10.0, "cruise": True, "schedule": "gain"}, episodes=64,
                              epochs=15)  # fmt: skip
    metrics = warm(fresh.actor, fresh.critic, env, gamma=0.99)
    assert metrics["warm_start/frames"] == 64 * 40
    assert metrics["warm_start/schedule_accuracy"] > 0.85
    assert metrics["warm_start/offload_accuracy"] > 0.95
    assert metrics["warm_start/explained_variance"] > 0.5
    costs = {}
    for name, policy in (("clone", fresh.actor), ("random", random_policy(env)),
                         ("heuristic", greedy_policy(env, 10.0, True, "gain"))):  # fmt: skip
        env.set_seed(1)
        costs[name] = evaluate_episodes(env, policy, 16, 40)["cost"].mean().item()
    assert costs["clone"] < (costs["heuristic"] + costs["random"]) / 2, costs
    scale = [p for n, p in fresh.actor.named_parameters() if n.endswith("log_scale")]
    torch.testing.assert_close(scale[0].exp(), torch.full_like(scale[0], 0.3))


def test_demonstrations_count_in_the_frames_and_a_resume_does_not_replay_them(tmp_path):
    Experiment(composed(*WARM), tmp_path / "run", name="cadrl_warm").run()
    rows = read_rows(tmp_path / "run" / "metrics.csv", 10**9)
    # 20 episodes in rounds of trainer=smoke's 10 envs x env.horizon 100 slots
    assert rows[0]["frames"] == 2000 == rows[0]["warm_start/frames"] and rows[0]["iteration"] == 0
    assert "eval/cost" in rows[0] and rows[0]["warm_start/schedule_accuracy"] > 0
    assert [r["frames"] for r in rows[1:]] == [3000, 4000]  # trainer.total_frames 4000 in all
    part = composed(*WARM, "trainer.total_frames=3000")
    Experiment(part, tmp_path / "part", name="cadrl_warm").run()
    resumed = composed(*WARM, f"resume={tmp_path / 'part'}")
    experiment = Experiment(resumed, tmp_path / "ignored", name="cadrl_warm")
    assert experiment.agent.pretraining_frames == 0 and experiment.frames == 3000
    experiment.run()
    rows = read_rows(tmp_path / "part" / "metrics.csv", 10**9)
    assert [r["frames"] for r in rows] == [2000, 3000, 4000]


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ("agent.warm_start.episodes=0", "agent.warm_start.episodes"),
        ("agent.warm_start.move_scale=0", "agent.warm_start.move_scale"),
        ("agent.warm_start.heuristic.speed=30", "agent.warm_start.heuristic.speed"),
        ("agent.warm_start.heuristic.schedule=near", "agent.warm_start.heuristic.schedule"),
        ("+agent.warm_start.heuristic.sped=10", "agent.warm_start.heuristic"),
        (
            "agent/warm_start=planner agent.warm_start.planner.horizon=0",
            "agent.warm_start.planner.horizon",
        ),
        ("agent/warm_start=planner +agent.warm_start.planner.depth=3", "agent.warm_start.planner"),
        ("agent/warm_start=planner agent.warm_start.seed=94967296", "agent.warm_start.seed"),
    ],
)
def test_bad_warm_start_options_name_the_field(tmp_path, override, field):
    with pytest.raises(ConfigError, match=rf"^{field.replace('.', '[.]')}\b"):
        Experiment(composed(*WARM, *override.split()), tmp_path / "run", name="cadrl_warm")


def test_the_warm_start_needs_the_uav_env():
    env = make_env(2, n_sensors=3)
    critic = make_critic(env.observation_spec["observation"].shape[-1], cells=[8])
    with pytest.raises(ValueError, match="env=uav"):
        HeuristicWarmStart(episodes=1)(None, critic, object(), gamma=0.99)


def test_the_planner_teacher_is_cloned_on_its_own_lookahead_stream():
    env = make_env(4, seed=0, n_sensors=4, horizon=30)
    cfg = composed("agent=cadrl_warm", "env.n_sensors=4", "env.horizon=30")
    from uav_torchrl.components import make_agent

    agent = make_agent(cfg.agent, env=env, device="cpu", warm_start=None)
    warm = HeuristicWarmStart({"speed": 10.0, "cruise": True, "schedule": "gain"},
                              planner={"horizon": 3, "samples": 2, "targets": 2,
                                       "speeds": [10.0]}, seed=5, episodes=4, epochs=1)  # fmt: skip
    teacher = warm._teacher(env)
    assert teacher.seed == 5 + TEACHER_SEED_OFFSET + LOOKAHEAD_SEED_OFFSET
    assert teacher.rule.schedule == "gain" and teacher.rule.speed == 10.0
    metrics = warm(agent.actor, agent.critic, env, gamma=0.99)
    assert metrics["warm_start/frames"] == 4 * 30 and metrics["warm_start/teacher_cost"] > 0
