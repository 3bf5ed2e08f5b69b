"""CADRL's update rule (uav_torchrl.agents.update.LossUpdate): how it builds a loss from its
signature, picks the value estimator, chooses the optimisation by what the loss provides, and
keeps what a resume needs."""

from __future__ import annotations

from functools import partial

import pytest
import torch
from tensordict import TensorDict
from torchrl.objectives import KLPENPPOLoss, LossModule, ReinforceLoss

from uav_torchrl.agents.cadrl import CADRL
from uav_torchrl.envs import make_uav_env
from uav_torchrl.errors import ComponentError, ConfigError
from uav_torchrl.objectives import TRPOLoss

ACTOR = {"trunk": {"cells": [16]}, "schedule_head": "linear"}


@pytest.fixture(scope="module")
def env():
    return make_uav_env(n_sensors=3, batch_size=[4], seed=0)


def agent(env, loss, **options) -> CADRL:
    return CADRL(env, loss, actor=ACTOR, critic={"cells": [16]}, **options)


def batch(env, agent: CADRL) -> TensorDict:
    with torch.no_grad():
        return env.rollout(8, agent.policy, break_when_any_done=False)


class OtherNames(LossModule):
    """A loss whose signature names the networks its own way."""

    def __init__(self, policy, value_network=None):
        super().__init__()
        self.policy, self.value_network = policy, value_network

    def forward(self, td):
        value = self.value_network(td.select(*self.value_network.in_keys))["state_value"]
        return TensorDict({"loss_value": (value - td["value_target"]).pow(2).mean()})


def test_a_loss_gets_the_networks_under_its_own_names_and_torchrls_estimator(env):
    cadrl = agent(env, OtherNames)
    loss = cadrl.rule.loss
    assert loss.policy is cadrl.actor and loss.value_network is cadrl.critic
    assert type(loss.value_estimator).__name__ == "GAE"  # TorchRL's, on the agent's critic
    assert loss.value_estimator.gamma == 0.99 and loss.value_estimator.lmbda == 0.95
    metrics = cadrl.update(batch(env, cadrl))
    assert set(metrics) == {"loss/value"}


def test_trpo_steps_its_actor_itself_and_the_optimiser_the_critic_alone(env):
    cadrl = agent(env, partial(TRPOLoss, max_kl=0.02), optim={"minibatch_size": 16})
    assert cadrl.rule.own_actor_step
    assert {id(p) for p in cadrl.rule.params} == {id(p) for p in cadrl.critic.parameters()}
    metrics = cadrl.update(batch(env, cadrl))
    assert {"loss/kl", "loss/accepted", "loss/critic", "loss/explained_variance"} <= set(metrics)
    with pytest.raises(
        ConfigError,
        match=r"^optim\.max_grad_norm=0\.5 out of range: allowed "
        r"null with uav_torchrl\.objectives\.trpo\.TRPOLoss",
    ):
        agent(env, TRPOLoss, optim={"max_grad_norm": 0.5})


def test_a_gradient_loss_steps_every_parameter_with_the_optimiser_of_its_node(env):
    sgd = partial(torch.optim.SGD, lr=1e-5)
    cadrl = agent(env, ReinforceLoss, optim={"optimizer": sgd, "epochs": 2,
                                             "minibatch_size": 16})  # fmt: skip
    assert isinstance(cadrl.rule.optimizer, torch.optim.SGD)
    assert {id(p) for p in cadrl.rule.params} == {id(p) for p in cadrl.rule.loss.parameters()}
    metrics = cadrl.update(batch(env, cadrl))
    assert set(metrics) == {"loss/actor", "loss/value"}


@pytest.mark.parametrize(
    ("options", "expected"),
    [({"value_estimator": "vtrace"}, r"^value_estimator='vtrace' is unknown: allowed one of "
                                     r"\['gae', 'td_lambda', 'td0', 'td1'\]"),
     ({"value_estimator": "td1"}, r"^value_estimator='td1' is not supported by the loss: "
                                  r"allowed one uav_torchrl\.objectives\.trpo\.TRPOLoss supports"),
     ({"optim": {"epochs": 0}}, r"^optim\.epochs=0 out of range"),
     ({"optim": {"optimizer": partial(torch.optim.Adam, lrr=1.0)}},
      r"^optim\.optimizer\._target_='torch\.optim\.adam\.Adam' does not fit")],
)  # fmt: skip
def test_a_bad_option_of_the_update_is_named(env, options, expected):
    with pytest.raises(ConfigError, match=expected):
        agent(env, TRPOLoss, **options)


def test_a_component_that_builds_no_loss_module_is_named(env):
    with pytest.raises(ConfigError, match=r"^loss\._target_='.*make_linear' built a Linear"):
        agent(env, make_linear)


def make_linear(actor_network, critic_network):
    return torch.nn.Linear(2, 2)


class NoTerms(OtherNames):
    def forward(self, td):
        return TensorDict({"value": super().forward(td)["loss_value"]})


def test_a_loss_with_no_loss_term_is_named(env):
    cadrl = agent(env, NoTerms)
    with pytest.raises(ComponentError, match=r"NoTerms gave no loss_\* term \(its outputs: "
                                             r"\['value'\]\)"):  # fmt: skip
        cadrl.update(batch(env, cadrl))


def test_the_losss_own_state_is_checkpointed(env):
    cadrl = agent(env, KLPENPPOLoss, optim={"epochs": 1, "minibatch_size": 8})
    cadrl.update(batch(env, cadrl))
    beta = cadrl.rule.loss.beta.clone()
    assert beta != 1.0  # adapted to the KL of every minibatch
    state = cadrl.checkpoint_state()
    fresh = agent(env, KLPENPPOLoss, optim={"epochs": 1, "minibatch_size": 8})
    fresh.load_checkpoint_state(state)
    assert torch.equal(fresh.rule.loss.beta, beta)
    assert (
        fresh.rule.optimizer.state_dict()["state"].keys()
        == state["optimizers"]["optimizer"]["state"].keys()
    )


def test_an_agent_for_evaluation_has_no_update_rule(env):
    cadrl = agent(env, None)
    assert cadrl.rule is None and cadrl.checkpoint_state()["optimizers"] == {}
    with pytest.raises(RuntimeError, match="without a loss"):
        cadrl.update(batch(env, cadrl))
