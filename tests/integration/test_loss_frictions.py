"""Issue 31's frictions, each as a user meets it: a TorchRL loss given on the command line, a
``LossModule`` of one's own (optimised by the framework, or stopped in one line when its outputs
cannot be stepped), a component that cannot be imported or whose constructor rejects its
arguments, a checkpoint evaluated where its loss is not importable, and ``--help`` with the
user's config dir."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

from tests.conftest import CONF_DIR
from uav_torchrl.errors import (
    EXIT_BAD_INPUT,
    EXIT_DIVERGED,
    ComponentError,
    TrainingDivergedError,
)
from uav_torchrl.training.experiment import Experiment
from uav_torchrl.training.logging import read_rows

BASE = ["trainer=smoke", "trainer.total_frames=1000", "env.n_sensors=5", "logger=none",
        "compare_baselines=false"]  # fmt: skip
SMALL = [*BASE, "agent.actor.trunk.cells=[32]", "agent.critic.cells=[32]"]
HINT = "(set HYDRA_FULL_ERROR=1 for the traceback)"
TRAINED = ["~agent/loss", "+agent.loss={_target_:my_ext.losses.PolicyGradient}"]

# A user's package: a LossModule of their own, and four that the framework cannot step.
LOSSES = '''
import torch
from tensordict import TensorDict
from torchrl.objectives import LossModule

from uav_torchrl.objectives import head_log_probs


class PolicyGradient(LossModule):
    """-mean(log pi(a|s) A) and the critic's squared error, on the batch's GAE entries."""

    def __init__(self, actor_network, critic_network, scale=1.0):
        super().__init__()
        self.actor_network, self.critic_network, self.scale = actor_network, critic_network, scale

    def terms(self, td):
        log_prob = sum(head_log_probs(self.actor_network.get_dist(td), td).values())
        value = self.critic_network(td.select(*self.critic_network.in_keys))["state_value"]
        policy = -(log_prob * td["advantage"].reshape(log_prob.shape))
        return policy, (value - td["value_target"]).pow(2)

    def forward(self, td):
        policy, value = self.terms(td)
        return TensorDict({"loss_policy": self.scale * policy.mean(),
                           "loss_value": self.scale * value.mean(), "batch": float(td.numel())})


class PerSample(PolicyGradient):  # forgets to reduce its policy term
    def forward(self, td):
        policy, value = self.terms(td)
        return TensorDict({"loss_policy": policy, "loss_value": value.mean()}, batch_size=[])


class Detached(PolicyGradient):  # its terms carry no gradient
    def forward(self, td):
        return TensorDict({k: v.detach() for k, v in super().forward(td).items()})


class NonFinite(PolicyGradient):
    def forward(self, td):
        out = super().forward(td)
        out["loss_value"] = out["loss_value"] * float("nan")
        return out
'''


def cli(cwd, module, *args):
    env = {k: v for k, v in os.environ.items() if k not in ("HYDRA_FULL_ERROR", "PYTHONPATH")}
    return subprocess.run([sys.executable, "-m", f"uav_torchrl.{module}", *args], cwd=cwd,
                          capture_output=True, text=True, env=env, timeout=300)  # fmt: skip


def one_line_error(out, status=EXIT_BAD_INPUT) -> str:
    assert out.returncode == status, (out.returncode, out.stderr[-3000:])
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 2 and lines[1] == HINT, out.stderr[-3000:]
    return lines[0]


@pytest.fixture
def user_dir(tmp_path, monkeypatch) -> Path:
    """A directory with the user's package ``my_ext``, importable in this process too."""
    (tmp_path / "my_ext").mkdir()
    (tmp_path / "my_ext" / "__init__.py").write_text("")
    (tmp_path / "my_ext" / "losses.py").write_text(LOSSES)
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def experiment(run_dir, *overrides) -> Experiment:
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=[*SMALL, *overrides])
    return Experiment(cfg, run_dir, name="cadrl")


def parameters(module: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in module.parameters()]


# -- a TorchRL loss on the command line -------------------------------------------------------
def test_a_torchrl_loss_given_on_the_command_line_trains_on_the_hybrid_action(tmp_path):
    # A2CLoss: TorchRL 0.14.1 rejects gamma in its constructor and fails on a composite action
    out = cli(tmp_path, "train", *SMALL, "logger=csv", "hydra.run.dir=run", "~agent/loss",
              "+agent.loss={_target_:torchrl.objectives.A2CLoss}")  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    (row,) = read_rows(tmp_path / "run" / "metrics.csv", 10**9)
    for key in ("loss/objective", "loss/critic", "loss/entropy"):
        assert isinstance(row[key], float) and torch.isfinite(torch.tensor(row[key])), (key, row)
    saved = torch.load(tmp_path / "run" / "checkpoints" / "last.pt", weights_only=True)
    assert saved["config"]["agent"]["loss"]["_target_"] == "torchrl.objectives.A2CLoss"


# -- a LossModule of one's own ----------------------------------------------------------------
def test_a_loss_module_of_ones_own_is_stepped_by_the_framework(user_dir):
    run = experiment(user_dir / "run", *TRAINED, "+agent.loss.scale=2.0")
    actor, critic = parameters(run.agent.actor), parameters(run.agent.critic)
    run.run()
    for before, module in ((actor, run.agent.actor), (critic, run.agent.critic)):
        assert any(not torch.equal(a, b) for a, b in zip(before, module.parameters(), strict=True))
    (row,) = read_rows(user_dir / "run" / "metrics.csv", 10**9)
    assert {"loss/policy", "loss/value", "loss/batch"} <= set(row)
    assert all(isinstance(row[k], float) for k in row if k.startswith("loss/")), row
    # the mean over the iteration's steps, each of 15 minibatches of 64 and one of 40
    assert row["loss/batch"] == 1000 / 16


@pytest.mark.parametrize(
    ("loss", "error", "expected"),
    [("PerSample", ComponentError, "gave loss_policy of shape [64]: every loss_* term must be "
                                   "a scalar"),
     ("Detached", ComponentError, "its loss_* terms ['loss_policy', 'loss_value'] have no "
                                  "gradient"),
     ("NonFinite", TrainingDivergedError, "gave loss_value=nan")],
)  # fmt: skip
def test_a_loss_whose_outputs_cannot_be_stepped_stops_the_run_naming_it_and_the_key(
    user_dir, loss, error, expected
):
    run = experiment(
        user_dir / "run", "~agent/loss", f"+agent.loss={{_target_:my_ext.losses.{loss}}}"
    )
    with pytest.raises(error) as caught:
        run.run()
    message = str(caught.value)
    assert f"agent.loss._target_=my_ext.losses.{loss}" in message and expected in message, message
    assert not (user_dir / "run" / "metrics.csv").exists()  # nothing of that iteration logged


def test_an_iteration_that_changes_no_parameter_stops_the_run(user_dir):
    # a zero weight: every term has a gradient, all of it zero, and Adam moves nothing
    run = experiment(user_dir / "run", *TRAINED, "+agent.loss.scale=0.0")
    with pytest.raises(ComponentError) as caught:
        run.run()
    assert str(caught.value).startswith(
        "agent.loss._target_=my_ext.losses.PolicyGradient: no parameter of the actor or critic "
        "changed in an iteration: the gradients of its loss_* terms are all zero"
    ), caught.value


def test_a_loss_that_cannot_be_stepped_exits_with_one_line_and_status_2(user_dir):
    out = cli(user_dir, "train", *SMALL, "hydra.run.dir=run", "~agent/loss",
              "+agent.loss={_target_:my_ext.losses.PerSample}")  # fmt: skip
    line = one_line_error(out)
    assert line.startswith("error: agent.loss._target_=my_ext.losses.PerSample gave "), line
    out = cli(user_dir, "train", *SMALL, "hydra.run.dir=run2", "~agent/loss",
              "+agent.loss={_target_:my_ext.losses.NonFinite}")  # fmt: skip
    line = one_line_error(out, EXIT_DIVERGED)
    assert "agent.loss._target_=my_ext.losses.NonFinite gave loss_value=nan" in line, line


def test_an_update_whose_metrics_are_not_numbers_stops_before_anything_is_logged(tmp_path):
    run = experiment(tmp_path / "run")
    update = run.agent.update
    run.agent.update = lambda batch: {**update(batch), "loss/mine": torch.tensor(1.0)}
    with pytest.raises(ComponentError) as caught:
        run.run()
    assert str(caught.value).startswith(
        "agent._target_=uav_torchrl.agents.cadrl.CADRL: its update returned "
        "loss/mine=tensor(1.), not a number"
    ), caught.value
    assert not (tmp_path / "run" / "metrics.csv").exists()


# -- a component that cannot be imported, or rejects its arguments ---------------------------
@pytest.mark.parametrize(
    ("args", "expected"),
    [(["~agent/critic", "+agent.critic={_target_:my_ext.nets.Nope}"],
      "error: agent.critic._target_='my_ext.nets.Nope' cannot be imported"),
     (["~agent/loss", "+agent.loss={_target_:my_ext.losses.Nope}"],
      "error: agent.loss._target_='my_ext.losses.Nope' cannot be imported"),
     (["env._target_=my_ext.envs.Nope"],
      "error: env._target_='my_ext.envs.Nope' cannot be imported"),
     (["~agent/loss", "+agent.loss={_target_:torchrl.objectives.A2CLoss,gamma:0.9}"],
      "error: agent.loss._target_='torchrl.objectives.a2c.A2CLoss' rejects its arguments "
      "(TypeError: Passing gamma"),
     (["~agent/loss", "+agent.loss={_target_:torchrl.objectives.TD3Loss}"],
      "error: agent.loss._target_='torchrl.objectives.td3.TD3Loss' does not fit (")],
)  # fmt: skip
def test_a_component_that_cannot_be_built_is_one_line_naming_its_node_and_leaves_no_run_dir(
    user_dir, args, expected
):
    line = one_line_error(cli(user_dir, "train", *BASE, *args))
    assert line.startswith(expected), line
    assert not (user_dir / "outputs").exists()


# -- evaluation needs the policy only ---------------------------------------------------------
def test_a_checkpoint_evaluates_where_its_loss_cannot_be_imported(user_dir, tmp_path_factory):
    experiment(user_dir / "run", *TRAINED).run()
    elsewhere = tmp_path_factory.mktemp("elsewhere")  # my_ext is not importable from there
    out = cli(elsewhere, "evaluate", f"checkpoint={user_dir / 'run'}", "eval.episodes=2",
              "eval.num_envs=2", "hydra.run.dir=eval")  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    assert json.loads((elsewhere / "eval" / "eval.json").read_text())["metrics"]["cost"]["n"] == 2


# -- --help with the user's config dir --------------------------------------------------------
def test_help_lists_the_options_of_the_users_config_dirs(tmp_path):
    files = {"agent/loss/mine.yaml": "# My own loss.\n_target_: my_ext.losses.Mine\n",
             "agent/actor/trunk/gated.yaml": "# A gated trunk.\n_target_: my_ext.G\n",
             "agent/sampler/uniform.yaml": "# A group of my own.\nx: 1\n"}  # fmt: skip
    for name, text in files.items():
        path = tmp_path / "my_conf" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    out = cli(tmp_path, "train", "hydra.searchpath=[file://my_conf]", "--help")
    assert out.returncode == 0, out.stderr[-3000:]
    lines = out.stdout.splitlines()
    for group, option, summary in [("agent/loss", "mine", "My own loss."),
                                   ("agent/loss", "trpo", ""),
                                   ("agent/actor/trunk", "gated", "A gated trunk."),
                                   ("agent/sampler", "uniform", "A group of my own.")]:  # fmt: skip
        start = lines.index(f"{group}:") + 1
        block = []
        for line in lines[start:]:
            if not line.startswith("  "):
                break
            block.append(line.split(None, 1))
        assert any(b[0] == option and (not summary or b[1] == summary) for b in block), block
