"""The off-policy agents (DQN, DDPG, P-DQN, MP-DQN) on the trainer's one loop: each composes,
trains ``trainer=smoke`` with its buffer, update schedule and annealed exploration, resumes
exactly (buffer, targets and noise included) and evaluates from its checkpoint."""

import json

import pytest
import torch
from hydra import compose, initialize_config_dir
from torchrl.objectives import DDPGLoss, DQNLoss

from tests.conftest import CONF_DIR
from uav_torchrl.envs.platform import ENV_ID as PLATFORM
from uav_torchrl.errors import ConfigError, user_error
from uav_torchrl.modules.hybrid import SensorScores
from uav_torchrl.objectives.pdqn import PDQNLoss
from uav_torchrl.training.experiment import Experiment
from uav_torchrl.training.logging import read_rows

NETS = {
    "dqn": ["agent.q_cells=[32]", "agent.grid.speed_levels=3", "agent.grid.turn_levels=3"],
    "ddpg": ["agent.actor_cells=[32]", "agent.critic_cells=[32]"],
    "pdqn": ["agent.parameter_cells=[32]", "agent.q_cells=[32]"],
    "mpdqn": ["agent.parameter_cells=[32]", "agent.q_cells=[32]"],
}
# 4000 frames through a 1500-transition buffer: it wraps, so a resume must restore its cursor
SMALL = ["trainer=smoke", "env.n_sensors=5", "logger=none", "agent.replay.buffer_size=1500",
         "agent.exploration.annealing_frames=3000"]  # fmt: skip


def composed(*overrides):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=list(overrides))


def run(tmp_path, agent, *overrides, name="run"):
    cfg = composed(f"agent={agent}", *SMALL, *NETS[agent], *overrides)
    return Experiment(cfg, tmp_path / name, name=agent)


def rows(path):
    return [{k: v for k, v in r.items() if not k.startswith("time/")}
            for r in read_rows(path / "metrics.csv", 10**9)]  # fmt: skip


# a hard target update copies after every 400th update: at 400, the first one after the resume
# at 250 updates (its counter is in the checkpoint)
HARD = ["agent/target=hard", "agent.target.value_network_update_interval=399"]
GUMBEL = ["agent.discrete=gumbel", "agent.critic_schedule_head=per_sensor"]


@pytest.mark.parametrize(
    ("agent", "extra"),
    [(a, []) for a in sorted(NETS)] + [("dqn", HARD), ("ddpg", GUMBEL)],
    ids=str,
)
def test_each_agent_trains_the_smoke_budget_and_resumes_exactly(tmp_path, agent, extra):
    report = run(tmp_path, agent, *extra, name="full").run()
    full = rows(tmp_path / "full")
    assert [r["frames"] for r in full] == [1000, 2000, 3000, 4000]
    # warm-up 1000 frames, then 0.25 updates a frame: floor(0.25 (frames - 1000))
    assert [r["train/updates"] for r in full] == [0.0, 250.0, 500.0, 750.0]
    assert "loss/value" in full[1] and "loss/value" not in full[0]
    assert full[-1]["train/buffer_frames"] == 1500.0
    noise = "train/sigma" if agent == "ddpg" else "train/epsilon"
    init, end = (1.0, 0.1) if agent == "ddpg" else (1.0, 0.05)
    assert full[0][noise] == pytest.approx(init - (init - end) * 1000 / 3000, rel=1e-4)
    assert full[-1][noise] == pytest.approx(end, rel=1e-4)  # annealed over 3000 frames, then held
    assert report["policy"] == agent and "cost" in report["metrics"]

    run(tmp_path, agent, *extra, "trainer.total_frames=2000", name="part").run()
    resumed = composed(f"agent={agent}", *SMALL, *NETS[agent], *extra,
                       f"resume={tmp_path / 'part'}")  # fmt: skip
    Experiment(resumed, tmp_path / "ignored", name=agent).run()
    assert rows(tmp_path / "part") == full
    a = torch.load(tmp_path / "full" / "checkpoints" / "last.pt", weights_only=True)
    b = torch.load(tmp_path / "part" / "checkpoints" / "last.pt", weights_only=True)
    for key, value in a["agent"]["modules"].items():  # targets and exploration state included
        torch.testing.assert_close(b["agent"]["modules"][key], value, rtol=0, atol=0)
    assert b["agent"]["buffer"]["writer"] == a["agent"]["buffer"]["writer"]
    torch.testing.assert_close(b["agent"]["buffer"]["data"], a["agent"]["buffer"]["data"])


def test_the_evaluate_entry_point_runs_an_off_policy_checkpoint(tmp_path):
    from uav_torchrl.evaluate import run as evaluate

    run(tmp_path, "pdqn", "trainer.total_frames=2000").run()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("evaluate", overrides=[f"checkpoint={tmp_path / 'run'}", "eval.episodes=3",
                                             f"eval.output={tmp_path}/ev.json"])  # fmt: skip
    report = evaluate(cfg, "greedy", tmp_path, [])
    assert report["policy"] == "pdqn" and report["episodes"] == 3
    assert json.loads((tmp_path / "ev.json").read_text())["metrics"]["cost"]["n"] == 3


def test_a_checkpoint_of_other_networks_is_a_clear_error(tmp_path):
    from uav_torchrl.evaluate import load_agent
    from uav_torchrl.training.checkpoint import CheckpointError

    run(tmp_path, "ddpg", "trainer.total_frames=2000").run()
    path = tmp_path / "run" / "checkpoints" / "last.pt"
    payload = torch.load(path, weights_only=False)
    payload["config"]["agent"]["critic_schedule_head"] = "per_sensor"  # other critic widths
    torch.save(payload, path)
    with pytest.raises(CheckpointError, match=r"does not fit the agent its own config builds "
                       r"\(The size of tensor a .*another version of uav_torchrl\?"):  # fmt: skip
        load_agent(tmp_path / "run", [], "cpu")


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ("agent.replay.batch_size=2000", "agent.replay.batch_size"),
        ("agent.replay.utd_ratio=0", "agent.replay.utd_ratio"),
        ("agent.exploration.eps_end=2.0", "agent.exploration.eps_end"),
        ("agent.gamma=1.5", "agent.gamma"),
        ("agent.q_head=branching", "agent.q_head"),
    ],
)
def test_bad_off_policy_values_name_their_field(tmp_path, override, field):
    with pytest.raises(ConfigError, match=rf"^{field}="):
        run(tmp_path, "dqn", override)


@pytest.mark.parametrize(
    ("override", "match"),
    [
        ("agent.discrete=softmax", r"^agent\.discrete='softmax'.*argmax.*gumbel"),
        ("agent.discrete=gumbel agent.temperature=0", r"^agent\.temperature=0"),
        ("agent.critic_schedule_head=joint", r"^agent\.critic_schedule_head='joint'.*per_sensor"),
    ],
)
def test_bad_ddpg_encodings_name_their_field(tmp_path, override, match):
    with pytest.raises(ConfigError, match=match):
        run(tmp_path, "ddpg", *override.split())


def test_dqn_trains_with_the_factored_q_head(tmp_path):
    from uav_torchrl.modules.hybrid import FactoredQ

    experiment = run(tmp_path, "dqn", "agent.q_head=factored", "trainer.total_frames=2000")
    report = experiment.run()
    assert any(isinstance(m, FactoredQ) for m in experiment.agent.modules())
    last = rows(tmp_path / "run")[-1]
    assert last["train/updates"] == 250.0 and last["loss/value"] > 0
    assert report["policy"] == "dqn" and "cost" in report["metrics"]


def test_hard_target_updates_copy_the_network_every_interval(tmp_path):
    # TorchRL's HardUpdate copies on the step after `interval` steps: at 250, 500 and 750
    experiment = run(tmp_path, "dqn", *HARD[:1], "agent.target.value_network_update_interval=249")
    experiment.run()
    loss = experiment.agent.loss
    for key, value in loss.value_network_params.items(True, True):
        torch.testing.assert_close(loss.target_value_network_params[key], value.data)


GYM_TASKS = {"dqn": "CartPole-v1", "ddpg": "Pendulum-v1", "pdqn": PLATFORM, "mpdqn": PLATFORM}


def gym_run(tmp_path, agent, *overrides, name="gym"):
    cfg = composed(f"agent={agent}", "env=gym", f"env.id={GYM_TASKS[agent]}", "trainer=smoke",
                   "logger=none", "compare_baselines=false", *NETS[agent],
                   *overrides)  # fmt: skip
    return Experiment(cfg, tmp_path / name, name=agent)


@pytest.mark.parametrize("agent", sorted(GYM_TASKS))
def test_each_agent_trains_on_a_gymnasium_task_its_space_takes_and_resumes(tmp_path, agent):
    from uav_torchrl.evaluate import load_agent

    experiment = gym_run(tmp_path, agent, "trainer.total_frames=2000")
    report = experiment.run()
    assert report["metrics"]["return"]["n"] == 4 and "cost" not in report["metrics"]
    assert not any(isinstance(m, SensorScores) for m in experiment.agent.modules())  # auto: off
    assert rows(tmp_path / "gym")[-1]["train/updates"] == 250.0  # from the buffer, after warm-up
    resumed = composed(f"agent={agent}", "env=gym", f"env.id={GYM_TASKS[agent]}", "trainer=smoke",
                       "logger=none", *NETS[agent], f"resume={tmp_path / 'gym'}",
                       "trainer.total_frames=3000")  # fmt: skip
    Experiment(resumed, tmp_path / "ignored", name=agent).run()
    assert [r["frames"] for r in rows(tmp_path / "gym")] == [1000, 2000, 3000]
    agent_back, _, _ = load_agent(tmp_path / "gym", [], "cpu")  # what evaluate runs
    assert type(agent_back) is type(experiment.agent)


@pytest.mark.parametrize(
    ("agent", "override", "match"),
    [
        ("dqn", "agent.q_head=factored", r"^agent\.q_head='factored' needs the UAV env.*flat or "
         r"dueling on a gymnasium task"),
        ("dqn", "agent.schedule_head=per_sensor", r"^agent\.schedule_head='per_sensor' needs the "
         r"UAV env"),
        ("ddpg", "agent.discrete=gumbel", r"^agent\.discrete='gumbel' needs the UAV env"),
        ("ddpg", "agent.critic_schedule_head=per_sensor", r"^agent\.critic_schedule_head="),
        ("pdqn", "agent.schedule_head=per_sensor", r"^agent\.schedule_head='per_sensor'"),
    ],
)  # fmt: skip
def test_a_uav_only_option_on_a_gymnasium_task_names_its_field(tmp_path, agent, override, match):
    with pytest.raises(ConfigError, match=match):
        gym_run(tmp_path, agent, override)


def test_an_agent_on_a_space_it_cannot_act_in_is_one_line(tmp_path):
    cfg = composed("agent=dqn", "env=gym", "env.id=Pendulum-v1", "trainer=smoke", "logger=none")
    with pytest.raises(Exception) as err:  # through Hydra's InstantiationException
        Experiment(cfg, tmp_path / "run", name="dqn")
    found = user_error(err.value)
    assert isinstance(found, ValueError) and "agent=dqn acts in a Discrete action space" in str(
        found
    )


# -- agent.loss: the off-policy losses as _target_ nodes -----------------------------------------
class _Counting:
    """A user's loss subclass: its own option (``scale``, multiplying every ``loss*`` term) and
    a count of its forward calls, to show that it is what the agent trained with."""

    def __init__(self, *args, scale: float = 1.0, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.scale, self.calls = scale, 0

    def forward(self, tensordict):
        self.calls += 1
        out = super().forward(tensordict)
        for key in [k for k in out.keys() if k.startswith("loss")]:  # noqa: SIM118 (a TensorDict iterates its batch)
            out.set(key, out.get(key) * self.scale)
        return out


class CountingDQNLoss(_Counting, DQNLoss):
    pass


class CountingDDPGLoss(_Counting, DDPGLoss):
    pass


class CountingPDQNLoss(_Counting, PDQNLoss):
    pass


USER_LOSSES = {"dqn": CountingDQNLoss, "ddpg": CountingDDPGLoss, "pdqn": CountingPDQNLoss}


@pytest.mark.parametrize("agent", sorted(USER_LOSSES))
def test_a_users_loss_subclass_by_target_is_the_loss_trained(tmp_path, agent):
    cls = USER_LOSSES[agent]
    base = run(tmp_path, agent, "trainer.total_frames=2000", name="base")
    base.run()
    user = run(tmp_path, agent, "trainer.total_frames=2000",
               f"agent.loss._target_={__name__}.{cls.__name__}", "+agent.loss.scale=2.0",
               name="user")  # fmt: skip
    user.run()
    assert type(user.agent.loss) is cls and user.agent.loss.scale == 2.0
    assert user.agent.loss.calls == 250  # every update: 0.25 a frame after the 1000 of warm-up
    mine, default = rows(tmp_path / "user")[1], rows(tmp_path / "base")[1]
    assert mine["loss/value"] > 1.5 * default["loss/value"]  # its doubled losses were logged
    config = torch.load(tmp_path / "user" / "checkpoints" / "last.pt", weights_only=True)["config"]
    assert config["agent"]["loss"]["_target_"].endswith(cls.__name__)


@pytest.mark.parametrize(
    ("agent", "override", "match"),
    [
        ("dqn", "agent.loss._target_=torchrl.objectives.Nope",
         r"^agent\.loss\._target_='torchrl\.objectives\.Nope' cannot be imported"),
        ("dqn", "+agent.loss.bogus=1", r"^agent\.loss\._target_='torchrl\.objectives\..*"
         r"DQNLoss' does not fit .*'bogus'"),
        ("dqn", "agent.loss.loss_function=l3", r"^agent\.loss\.loss_function='l3' .*smooth_l1"),
        ("ddpg", "agent.loss._target_=torch.nn.Identity", r"^agent\.loss\._target_="
         r"'torch\.nn\.modules\.linear\.Identity' builds no LossModule"),
        ("pdqn", "agent.loss.loss_function=l1", r"^agent\.loss\.loss_function='l1' .*l2"),
    ],
)  # fmt: skip
def test_a_bad_loss_node_is_one_error_naming_it(tmp_path, agent, override, match):
    with pytest.raises(ConfigError, match=match):
        run(tmp_path, agent, override)


def test_a_bad_loss_target_exits_2_with_one_line(tmp_path):
    from tests.integration.test_frictions import cli, one_line_error

    line = one_line_error(cli(tmp_path, "train", "agent=dqn", "trainer=smoke",
                              "agent.loss._target_=my_ext.losses.Nope"))  # fmt: skip
    assert line.startswith("error: agent.loss._target_='my_ext.losses.Nope' cannot be imported")


@pytest.mark.parametrize("agent", ["dqn", "ddpg"])
def test_a_compiled_update_computes_the_eager_loss_and_trains(tmp_path, agent):
    experiment = run(tmp_path, agent, "trainer.compile_update=true", "trainer.total_frames=2000")
    compiled = experiment.agent
    assert compiled.__dict__.get("_loss_forward") is not None
    report = experiment.run()
    assert report["metrics"]["cost"]["n"] > 0
    sample = next(compiled.minibatches(1))
    eager, fast = compiled.loss(sample.clone()), compiled.loss_outputs(sample.clone())
    for key in [k for k in eager.keys() if k.startswith("loss_")]:  # noqa: SIM118 (a TensorDict iterates its rows)
        torch.testing.assert_close(fast[key], eager[key], rtol=1e-4, atol=1e-5)


def test_compile_update_on_an_agent_without_one_is_an_error_naming_it(tmp_path):
    cfg = composed("agent=cadrl", "trainer=smoke", "env.n_sensors=5", "logger=none",
                   "trainer.compile_update=true")  # fmt: skip
    with pytest.raises(ConfigError, match=r"^trainer\.compile_update=True.*false for agent=cadrl"):
        Experiment(cfg, tmp_path / "run", name="cadrl")


def test_dqn_trains_on_a_gymnasium_vector_env_whose_final_observations_reach_the_buffer(tmp_path):
    experiment = gym_run(tmp_path, "dqn", "env.vectorize=sync", "trainer.total_frames=2000")
    report = experiment.run()
    assert report["metrics"]["return"]["n"] == 4
    stored = experiment.agent.buffer[: len(experiment.agent.buffer)]
    done = stored["next", "done"].squeeze(-1)
    assert done.any()
    # an episode's last transition ends in its terminal observation (CartPole: the pole past
    # 12 degrees or the cart out of bounds), not in the next episode's first
    last = stored["next", "observation"][done & stored["next", "terminated"].squeeze(-1)]
    assert ((last[:, 2].abs() > 0.2094) | (last[:, 0].abs() > 2.4)).all()


def test_an_unknown_vectorize_names_its_field_and_the_choices(tmp_path):
    with pytest.raises(ConfigError, match=r"^env\.vectorize='async'.*serial.*sync"):
        gym_run(tmp_path, "dqn", "env.vectorize=async")
