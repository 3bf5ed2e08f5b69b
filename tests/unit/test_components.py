"""Components by ``_target_`` (uav_torchrl.components): how a node becomes an agent's part, what
the framework passes it, and the one-line errors of a component that does not fit."""

from __future__ import annotations

from functools import partial

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from torch import nn

from uav_torchrl.agents.cadrl import CADRL
from uav_torchrl.cli import CONF_DIR
from uav_torchrl.components import build, make_agent, with_implied_partials
from uav_torchrl.envs import make_uav_env
from uav_torchrl.envs.gym_task import make_gym_env
from uav_torchrl.errors import ConfigError
from uav_torchrl.modules import as_critic, make_critic
from uav_torchrl.objectives import TRPOLoss


def composed(*overrides: str):
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=list(overrides))


@pytest.fixture(scope="module")
def env():
    return make_uav_env(n_sensors=4, batch_size=[4], seed=0)


class TinyCritic(nn.Module):
    def __init__(self, observation_dim: int, width: int = 8) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(observation_dim, width), nn.Tanh(), nn.Linear(width, 1))

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return self.net(observation)


class NoWidthTrunk(nn.Module):  # says no out_features: the width comes from a forward pass
    def __init__(self, in_features: int) -> None:
        super().__init__()
        self.layer = nn.Linear(in_features, 12)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.layer(x))


def test_nested_targets_are_partial_the_agent_is_not() -> None:
    cfg = with_implied_partials(composed("agent=dqn").agent)
    assert "_partial_" not in cfg
    assert cfg.exploration._partial_ and cfg.target._partial_
    eager = {"_target_": "a", "x": {"_target_": "b", "_partial_": False}}
    cfg = with_implied_partials(OmegaConf.create(eager))
    assert cfg.x._partial_ is False  # a node that says so is left alone


def test_build_passes_the_framework_arguments_and_reads_legacy_options() -> None:
    net = build(partial(TinyCritic, width=5), make_critic, "critic", observation_dim=3)
    assert net.net[0].out_features == 5
    legacy = build({"cells": [7]}, make_critic, "critic", observation_dim=3)  # an old config
    assert legacy.module[0].out_features == 7


def test_a_component_that_does_not_take_the_arguments_is_named() -> None:
    def my_critic(hidden: int) -> nn.Module:
        return nn.Linear(hidden, 1)

    with pytest.raises(ConfigError, match=r"critic\._target_=.*my_critic.*\['observation_dim'\]"):
        build(partial(my_critic, hidden=3), make_critic, "critic", observation_dim=3)
    with pytest.raises(ConfigError, match=r"critic=3 is not a component"):
        build(3, make_critic, "critic", observation_dim=3)


def test_a_plain_critic_is_wrapped_and_a_wrong_module_refused() -> None:
    critic = as_critic(TinyCritic(3))
    assert critic.in_keys == ["observation"] and critic.out_keys == ["state_value"]
    from tensordict.nn import TensorDictModule

    wrong = TensorDictModule(nn.Linear(3, 1), in_keys=["observation"], out_keys=["value"])
    with pytest.raises(ConfigError, match=r"out_keys \['state_value'\]"):
        as_critic(wrong)


def test_cadrl_builds_user_components(env) -> None:
    agent = CADRL(
        env, loss=TRPOLoss, critic=partial(TinyCritic, width=6),
        actor={"trunk": partial(NoWidthTrunk), "schedule_head": "linear"},
    )  # fmt: skip
    assert isinstance(agent.critic.module, TinyCritic)
    net = agent.actor.module[0].module[0].module
    assert isinstance(net.trunk, NoWidthTrunk) and net.outputs["schedule"].in_features == 12
    td = env.reset()
    agent.actor(td)
    assert td["action", "schedule"].shape == (4,)


def test_the_config_error_of_a_component_names_its_full_key(env) -> None:
    cfg = composed("agent.actor.trunk.cells=[0]").agent
    with pytest.raises(ConfigError, match=r"^agent\.actor\.trunk\.cells="):
        make_agent(cfg, env=env, device="cpu")
    cfg = composed("agent.actor.heads.continuous.init_scale=-1").agent
    with pytest.raises(ConfigError, match=r"^agent\.actor\.heads\.continuous\.init_scale=-1 "):
        make_agent(cfg, env=env, device="cpu")


def test_a_user_exploration_module_without_step_or_eps(env) -> None:
    class Identity(nn.Module):  # no exploration at all: acts greedily
        def __init__(self, spec, action_key, device=None, action_mask_key=None) -> None:
            super().__init__()
            self.action_key = action_key

        def forward(self, td):
            return td

    cfg = composed("agent=dqn", "~agent/exploration", "agent.q_cells=[8]",
                   "agent.scorer_cells=[4]").agent  # fmt: skip
    agent = make_agent(cfg, env=env, device="cpu", exploration=partial(Identity))
    assert isinstance(agent.egreedy, Identity) and agent.exploration_metrics() == {}


def test_a_gymnasium_id_of_a_user_module(tmp_path, monkeypatch) -> None:
    (tmp_path / "user_gym.py").write_text(
        "import gymnasium\n"
        "gymnasium.register('user_gym/Cart-v9', entry_point="
        "'gymnasium.envs.classic_control:CartPoleEnv', max_episode_steps=7)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    env = make_gym_env("user_gym:user_gym/Cart-v9", batch_size=2, seed=0)
    assert env.max_episode_steps == 7
    with pytest.raises(ValueError, match=r"env.id='no_such_module:X-v0': cannot import"):
        make_gym_env("no_such_module:X-v0")


def test_a_node_inside_a_component_is_built_as_it_is() -> None:
    cfg = OmegaConf.create({"_target_": "a", "critic": {"_target_": "b", "act": {
        "_target_": "hydra.utils.get_class", "path": "torch.nn.ELU"}}})  # fmt: skip
    marked = with_implied_partials(cfg)
    assert marked.critic._partial_ and "_partial_" not in marked.critic.act


def test_a_misspelt_key_of_a_component_is_one_named_error(env) -> None:
    cfg = composed("~agent/critic", "+agent.critic={_target_:uav_torchrl.modules.make_critic,"
                   "cels:[8]}").agent  # fmt: skip
    with pytest.raises(ConfigError, match=r"^agent\.critic\._target_=.*\['cels'\]"):
        make_agent(cfg, env=env, device="cpu")


def test_a_missing_mandatory_value_names_its_full_key(env) -> None:
    with pytest.raises(ConfigError, match=r"^agent\.init_from='\?\?\?' is missing"):
        make_agent(composed("agent=tlcadrl").agent, env=env, device="cpu")


def test_an_old_actor_key_beside_the_new_node_is_refused(env) -> None:
    cfg = composed("+agent.actor.trunk_cells=[8]").agent
    with pytest.raises(ConfigError, match=r"^agent\.actor\.trunk_cells=\[8\] is an old key"):
        make_agent(cfg, env=env, device="cpu")


def test_a_batch_norm_trunk_is_probed_in_eval_mode_without_drawing_random_numbers(env) -> None:
    class NormTrunk(nn.Module):
        def __init__(self, in_features: int) -> None:
            super().__init__()
            self.net = nn.Sequential(nn.Linear(in_features, 6), nn.BatchNorm1d(6), nn.Dropout(0.5))

        def forward(self, x):
            return self.net(x)

    from uav_torchrl.modules.networks import feature_width

    trunk = NormTrunk(5)
    state = torch.get_rng_state()
    assert feature_width(trunk, 5) == 6 and trunk.training
    assert torch.equal(state, torch.get_rng_state())


@pytest.mark.parametrize("agent", ["cadrl", "mlcadrl", "dqn", "ddpg", "pdqn"])
def test_an_old_agent_config_upgrades_to_the_same_networks(env, agent) -> None:
    from uav_torchrl.components import upgraded

    extra = ["trainer.num_envs=75"] if agent == "mlcadrl" else []
    new = OmegaConf.to_container(composed(f"agent={agent}", *extra).agent, resolve=True)
    old = _as_before_components(new)
    assert upgraded(old) == new  # the checkpoint's config reads as today's
    assert upgraded(new) == new


def _as_before_components(agent: dict) -> dict:
    """An agent config as the project wrote it before its components were nodes."""
    import copy

    old = copy.deepcopy(agent)
    if "trunk" in old.get("actor", {}):
        trunk = old["actor"].pop("trunk")
        old["actor"].pop("heads")
        old["actor"]["trunk_cells"], old["actor"]["activation"] = (
            trunk["cells"],
            trunk["activation"],
        )
        old["critic"].pop("_target_"), old["critic"].pop("activation")
    for key in ("exploration", "parameter_noise"):
        if key in old:
            old[key].pop("_target_")
    if old["_target_"].split(".")[-1] in ("DQN", "DDPG", "PDQN"):  # their loss keys, not a node
        loss = old.pop("loss")
        loss.pop("_target_")
        if old["_target_"].endswith(".DDPG"):
            loss.clear()  # DDPG had none: TorchRL's default l2
        old.update(loss)
    return old


def test_an_agent_error_about_the_trainer_names_the_trainer_key(env) -> None:
    cfg = composed("agent=mlcadrl").agent  # 75 envs wanted, 4 given
    with pytest.raises(ConfigError, match=r"^trainer\.num_envs=4 "):
        make_agent(cfg, env=env, device="cpu")


# CADRL's update rules as the configs wrote them before agent.loss was a LossModule (issue 31)
OLD_RULES = {
    "trpo": {"_target_": "uav_torchrl.agents.cadrl.TRPOUpdate", "_partial_": True, "max_kl": 0.01,
             "damping": 0.1, "cg_iters": 10, "backtrack_iters": 10, "backtrack_coeff": 0.5,
             "kl_constraint": "separate", "critic_lr": 0.001, "critic_epochs": 3,
             "minibatch_size": 64, "normalize_advantage": True, "fisher_fraction": 0.1,
             "fvp": "gauss_newton"},
    "ppo": {"_target_": "uav_torchrl.agents.cadrl.PPOUpdate", "_partial_": True,
            "clip_epsilon": 0.2, "entropy_coef": 0.0, "critic_coef": 0.5, "lr": 3.0e-4,
            "epochs": 10, "minibatch_size": 64, "max_grad_norm": 0.5, "normalize_advantage": True},
}  # fmt: skip


@pytest.mark.parametrize("loss", sorted(OLD_RULES))
def test_an_old_update_rule_upgrades_to_the_loss_and_optim_of_today(env, loss) -> None:
    from uav_torchrl.components import upgraded

    new = OmegaConf.to_container(composed(f"agent/loss={loss}").agent, resolve=True)
    old = {k: v for k, v in new.items() if k not in ("optim", "value_estimator")}
    old["loss"] = OLD_RULES[loss]
    assert upgraded(old) == {k: v for k, v in new.items() if k != "value_estimator"}
    assert upgraded(new) == new


def test_a_target_that_cannot_be_imported_names_its_node(env) -> None:
    cfg = composed("agent.actor.trunk._target_=my_ext.Nope").agent
    expected = r"^agent\.actor\.trunk\._target_='my_ext\.Nope' cannot be imported \(No module"
    with pytest.raises(ConfigError, match=expected):
        make_agent(cfg, env=env, device="cpu")
    cfg = composed("agent.loss._target_=my_ext.Nope").agent
    agent = make_agent(cfg, env=env, device="cpu", loss=None, optim=None)  # not imported
    assert agent.rule is None
