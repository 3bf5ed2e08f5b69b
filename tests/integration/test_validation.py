"""The learned agents learn standard tasks through the same trainer (``env=gym``): each
validation study (``conf/experiment/validate_*.yaml``, docs/benchmarks.md) at a smoke budget ends
well above a random policy's return. The studies' 3-seed results at the published budgets are in
docs/benchmarks.md; these are the CI-sized checks that the same code still learns."""

import pytest
from hydra import compose, initialize_config_dir

from tests.conftest import CONF_DIR
from uav_torchrl.training.experiment import Experiment

FAST = ["logger=none", "trainer.eval_episodes=10", "trainer.checkpoint_interval=1000"]
# (agent, study, budget overrides, a random policy's mean return there, the bar the test sets;
# seed 0 here: DQN 103.7 (95.4 at 6144 frames before its vector env and compiled loss, 45.4
# after), CADRL 0.27 (its deterministic policy hops the first enemy and falls
# into the first gap); the studies' curves are in docs/benchmarks.md)
CASES = [
    ("dqn", "validate_dqn_cartpole", ["trainer.total_frames=8192", "trainer.eval_interval=32"],
     18.0, 50.0),
    ("ddpg", "validate_ddpg_pendulum", ["trainer.total_frames=5000", "trainer.eval_interval=25",
                                        "agent.replay.warmup_frames=1000",
                                        "agent.actor_cells=[64,64]", "agent.critic_cells=[64,64]"],
     -1205.0, -900.0),
    ("pdqn", "validate_pdqn_platform", ["trainer.total_frames=4000", "trainer.eval_interval=40",
                                        "agent.exploration.annealing_frames=2000"], 0.15, 0.5),
    ("mpdqn", "validate_pdqn_platform", ["trainer.total_frames=4000", "trainer.eval_interval=40",
                                         "agent.exploration.annealing_frames=2000"], 0.15, 0.5),
    ("cadrl", "validate_cadrl_platform", ["trainer.total_frames=20000", "trainer.eval_interval=10",
                                          "trainer.num_envs=10"], 0.15, 0.22),
]  # fmt: skip


@pytest.mark.parametrize(("agent", "study", "budget", "random", "bar"), CASES,
                         ids=[f"{a}-{s.split('_')[-1]}" for a, s, *_ in CASES])  # fmt: skip
def test_each_agent_learns_a_standard_task_at_a_smoke_budget(tmp_path, agent, study, budget,
                                                             random, bar):  # fmt: skip
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=[f"experiment={study}", f"agent={agent}", *FAST, *budget])
    report = Experiment(cfg, tmp_path, name=agent).run()
    del random  # the table's reference: each bar sits well above it
    assert report["metrics"]["return"]["mean"] > bar
