"""DQN over the paper's discretised action set (paper V-A, Mnih et al. 2015): speed levels x turn
levels x schedule x offload as one flat categorical action
(:class:`~uav_torchrl.modules.hybrid.ActionGrid`), TorchRL's ``QValueModule`` (padded sensors
masked), ``EGreedyModule`` exploration annealed over frames, TorchRL's ``DQNLoss`` (the
``agent.loss`` node: ``double_dqn``, ``loss_function``) with a TD(0) target and a soft or hard
target network.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictSequential
from torch import Tensor
from torchrl.data import Categorical
from torchrl.envs import EnvBase
from torchrl.modules import QValueModule
from torchrl.modules.models import DuelingMlpDQNet
from torchrl.objectives import DQNLoss, ValueEstimators

from uav_torchrl.agents.offpolicy import (
    OffPolicyAgent,
    build_loss,
    egreedy,
    exploration_factory,
)
from uav_torchrl.agents.spaces import discrete_leaf, resolve_schedule_head, uav_config, uav_only
from uav_torchrl.envs import UAVEnvConfig
from uav_torchrl.envs import keys as K
from uav_torchrl.errors import check_choice, check_number, check_widths, config_scope
from uav_torchrl.modules.hybrid import ActionGrid, FactoredQ, schedule_structure
from uav_torchrl.modules.networks import TensorModule, activation_class, make_mlp

INDEX = "action_index"  # the flat discrete action (int64 [*B])
ACTION_MASK = "action_mask"  # which flat actions exist (bool [*B, n])
Q_HEADS = ("flat", "dueling", "factored")


def q_values(obs_dim: int, cells: list[int], n: int, head: str, activation: str,
             device: str | torch.device,
             grid: ActionGrid | None = None) -> torch.nn.Module:  # fmt: skip
    """``observation -> [*B, n]`` Q-values: ``flat`` (the paper's: one output per action),
    ``dueling`` (TorchRL's ``DuelingMlpDQNet``: a state value plus centred advantages, Wang et
    al. 2016) or ``factored`` (:class:`FactoredQ`: value + move advantage + (schedule, offload)
    advantage; the UAV task's ``grid`` only)."""
    check_choice("q_head", head, Q_HEADS)
    if head == "flat":
        with config_scope("q_cells"):
            return make_mlp(obs_dim, cells, out_features=n, activation=activation, device=device)
    cells = check_widths("q_cells", cells)
    if head == "factored":
        if grid is None:
            raise uav_only("q_head", head, "flat or dueling")
        return FactoredQ(obs_dim, cells, grid.n // grid.pairs, grid.pairs, activation, device)
    trunk = {"in_features": obs_dim, "num_cells": cells[:-1], "out_features": cells[-1],
             "activation_class": activation_class(activation)}  # fmt: skip
    return DuelingMlpDQNet(n, mlp_kwargs_feature=trunk,
                           mlp_kwargs_output={"in_features": cells[-1], "depth": 0},
                           device=device)  # fmt: skip


class DQN(OffPolicyAgent):
    """The DQN baseline (``agent=dqn``).

    Args:
        env: the UAV env (its config sizes the action grid), or a gymnasium task with a
            ``Discrete`` action space (:mod:`~uav_torchrl.agents.spaces`).
        grid: :class:`~uav_torchrl.modules.hybrid.ActionGrid` options (``speed_levels``,
            ``turn_levels``; the UAV env only).
        q_cells, activation: the Q-network's hidden widths and activation.
        q_head: its outputs (:func:`q_values`): ``flat`` (the paper's), ``dueling`` or
            ``factored`` (the UAV env only).
        schedule_head, scorer_cells: ``per_sensor`` adds one shared MLP's score of SN ``b`` to
            every action that schedules ``b`` (CADRL's per-sensor head); ``linear``: the paper's
            plain Q-network (:func:`~uav_torchrl.modules.hybrid.schedule_structure`); ``auto``:
            ``per_sensor`` on the UAV env, ``linear`` elsewhere.
        exploration: epsilon-greedy ``eps_init``, ``eps_end``, ``annealing_frames``.
        loss: builds the loss (``agent/loss``, TorchRL's ``DQNLoss`` by default, or its
            options as a dict; ``double_dqn``: van Hasselt et al. 2016's target) with
            ``value_network`` (the Q-network writing ``action_value`` and ``action_index``),
            ``action_space="categorical"`` and ``delay_value=True`` (the target network); the
            agent then sets its ``action`` key and a TD(0) estimator of ``gamma``.
        gamma: discount. lr, max_grad_norm: Adam and gradient clipping.
        replay: :meth:`OffPolicyAgent._setup_replay`'s options.
        target: builds the target-network updater from the loss (``agent/target``).
        device: where the networks and the buffer live.
    """

    buffer_keys = (INDEX, K.SCHEDULE_MASK, ("next", K.SCHEDULE_MASK))

    def __init__(
        self, env: EnvBase, *, grid: dict, q_cells: list[int], activation: str = "relu",
        q_head: str = "flat",
        schedule_head: str = "auto", scorer_cells: list[int] = (64, 64), exploration: dict,
        loss: Callable[..., DQNLoss] | dict, gamma: float = 0.99, lr: float = 1e-3,
        max_grad_norm: float = 10.0, replay: dict, target: Callable[..., object],
        device: str | torch.device = "cpu",
    ) -> None:  # fmt: skip
        super().__init__()
        check_number("gamma", gamma, 0.0, 1.0)
        check_number("lr", lr, 0.0, low_open=True, high_open=True)
        cfg = uav_config(env)
        obs_dim = env.observation_spec[K.OBSERVATION].shape[-1]
        n, mask_key, masks, decode = self._action_set(env, cfg, grid, device)
        q_net = q_values(obs_dim, q_cells, n, q_head, activation, device, self.grid)
        head = resolve_schedule_head(schedule_head, env)
        if head == "per_sensor":
            q_net = schedule_structure(q_net, head, self.grid.schedule_of(), cfg.n_max,
                                       scorer_cells, device)  # fmt: skip
        self.q_network = TensorDictSequential(
            *masks,
            TensorModule(q_net, in_keys=[K.OBSERVATION], out_keys=["action_value"]),
            QValueModule(action_space="categorical", action_mask_key=mask_key,
                         out_keys=[INDEX, "action_value", "chosen_action_value"]),
        )  # fmt: skip
        explore = exploration_factory(exploration, egreedy, "exploration")
        self.egreedy = explore(spec=Categorical(n), action_key=INDEX, action_mask_key=mask_key,
                               device=device)  # fmt: skip
        self.exploration = (self.egreedy,)
        policy = TensorDictSequential(self.q_network, self.egreedy, decode)
        self.loss = build_loss(loss, DQNLoss, value_network=self.q_network,
                               action_space="categorical", delay_value=True)  # fmt: skip
        self.loss.set_keys(action=INDEX)
        self.loss.make_value_estimator(ValueEstimators.TD0, gamma=gamma)
        self.optimizer = torch.optim.Adam(q_net.parameters(), lr=lr, fused=True)
        self._setup_learning(policy, target, max_grad_norm, replay, gamma, device)

    def _action_set(
        self, env: EnvBase, cfg: UAVEnvConfig | None, grid: dict, device: str | torch.device
    ) -> tuple[int, str | None, list[torch.nn.Module], torch.nn.Module]:
        """The flat actions' count, their mask's key and the modules that write it (none on a
        gymnasium task: ``cfg`` None), and the module that writes the env's action from
        :data:`INDEX`."""
        if cfg is None:  # a gymnasium task: its Discrete(n) actions as they are
            key, n = discrete_leaf(env, "dqn")
            self.grid, self.buffer_keys = None, (INDEX,)
            return n, None, [], TensorModule(torch.nn.Identity(), in_keys=[INDEX], out_keys=[key])
        with config_scope("grid"):
            self.grid = ActionGrid(cfg.n_max, cfg.max_speed, cfg.max_turn, **grid).to(device)
        masks = [TensorModule(self.grid.mask, in_keys=[K.SCHEDULE_MASK], out_keys=[ACTION_MASK])]
        decode = TensorModule(self.grid, in_keys=[INDEX], out_keys=[K.MOVE, K.SCHEDULE, K.OFFLOAD])
        return self.grid.n, ACTION_MASK, masks, decode

    def learn(self, sample: TensorDictBase) -> dict[str, Tensor]:
        loss = self.loss_outputs(sample)["loss"]
        self._optimize(loss)
        return {"loss_value": loss.detach()}

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return {"q": self.optimizer}
