"""TorchRL's on-policy losses as CADRL's update (``agent/loss=...``): each trains on the UAV env's
hybrid action and on gymnasium tasks (a categorical and a continuous action) at a smoke budget,
with the optimisation of ``agent/optim``; the slow test holds each to a learning bar."""

from __future__ import annotations

import pytest
import torch
from hydra import compose, initialize_config_dir
from torchrl.envs.utils import RandomPolicy

from tests.conftest import CONF_DIR
from uav_torchrl.training.evaluation import evaluate_policy
from uav_torchrl.training.experiment import Experiment
from uav_torchrl.training.logging import read_rows

NETS = ["agent.actor.trunk.cells=[32]", "agent.critic.cells=[32]", "logger=none",
        "compare_baselines=false"]  # fmt: skip
ENVS = {
    "uav": ["env.n_sensors=5"],
    "cartpole": ["env=gym", "env.id=CartPole-v1"],
    "pendulum": ["env=gym", "env.id=Pendulum-v1"],
}
# The terms each loss sums (logged as loss/<name>) and a diagnostic of each.
TERMS = {
    "ppo": ({"objective", "critic"}, "clip_fraction"),
    "kl_ppo": ({"objective", "critic"}, "kl"),
    "a2c": ({"objective", "critic", "entropy"}, "entropy"),
    "reinforce": ({"actor", "value"}, None),
}


def experiment(run_dir, *overrides) -> Experiment:
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=list(overrides))
    return Experiment(cfg, run_dir, name="cadrl")


@pytest.mark.parametrize("env", list(ENVS))
@pytest.mark.parametrize("loss", list(TERMS))
def test_a_torchrl_loss_trains_the_actor_and_critic(tmp_path, loss, env):
    run = experiment(tmp_path / "run", f"agent/loss={loss}", *ENVS[env], *NETS, "trainer=smoke",
                     "trainer.total_frames=1000", "agent.optim.epochs=1")  # fmt: skip
    before = [p.detach().clone() for p in run.agent.parameters()]
    report = run.run()
    changed = [not torch.equal(b, p) for b, p in zip(before, run.agent.parameters(), strict=True)]
    assert sum(changed) > len(changed) / 2, changed  # the actor's and the critic's layers
    (row,) = read_rows(tmp_path / "run" / "metrics.csv", 10**9)
    terms, diagnostic = TERMS[loss]
    for name in terms | ({diagnostic} if diagnostic else set()):
        assert isinstance(row[f"loss/{name}"], float), (name, row)
        assert torch.isfinite(torch.tensor(row[f"loss/{name}"])), (name, row)
    assert report["frames"] == 1000


def test_the_value_estimator_is_a_choice(tmp_path):
    run = experiment(tmp_path / "run", "agent/loss=a2c", "agent.value_estimator=td0",
                     "trainer=smoke", *ENVS["uav"], *NETS)  # fmt: skip
    assert type(run.agent.rule.loss.value_estimator).__name__ == "TD0Estimator"
    assert run.agent.rule.loss.value_estimator.gamma == 0.99


@pytest.mark.slow
@pytest.mark.parametrize("loss", ["trpo", *TERMS])
def test_each_loss_learns_cartpole(tmp_path, loss):
    # 50k frames of CartPole (16 envs, batches of 2000); random balances 22 steps
    overrides = [f"agent/loss={loss}", *ENVS["cartpole"], "logger=none", "trainer=smoke",
                 "trainer.total_frames=50000", "trainer.frames_per_batch=2000",
                 "trainer.num_envs=16", "trainer.eval_interval=100", "trainer.eval_episodes=16",
                 "agent.actor.trunk.cells=[64,64]", "agent.critic.cells=[64,64]"]  # fmt: skip
    run = experiment(tmp_path / "run", *overrides)
    learned = run.run()["metrics"]["return"]["mean"]
    env = run.eval_env
    env.set_seed(run.cfg.seed + 1)  # the final evaluation's episodes
    random = evaluate_policy(env, RandomPolicy(env.full_action_spec), 16, env.max_episode_steps)
    print(f"{loss}: {learned:.1f}, random {random['return']['mean']:.1f}")
    assert learned > 4 * random["return"]["mean"], (learned, random["return"]["mean"])
