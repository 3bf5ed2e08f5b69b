"""P-DQN (paper V-A, Xiong et al. 2018) and MP-DQN (Bester et al. 2019) on the UAV task.

The discrete actions are the ``K = 2 (N_max + 1)`` (schedule, offload) pairs; each has two
continuous parameters, its move (speed, turn). The parameter network gives all ``2 K``
parameters, the Q-network scores the ``K`` pairs given them, the policy takes the best existing
pair and flies its move. Exploration: Gaussian noise on the parameters and epsilon-greedy on the
pair (TorchRL's ``AdditiveGaussianModule`` and ``EGreedyModule``, annealed over frames); the
loss is :class:`~uav_torchrl.objectives.pdqn.PDQNLoss`. ``multi_pass=true`` (``agent=mpdqn``)
scores each pair in its own pass, seeing only its own parameters.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictSequential
from torch import Tensor, nn
from torchrl.data import Categorical
from torchrl.envs import EnvBase
from torchrl.modules import QValueModule

from uav_torchrl.agents.offpolicy import (
    OffPolicyAgent,
    build_loss,
    egreedy,
    exploration_factory,
    gaussian,
    unit_box,
)
from uav_torchrl.agents.spaces import parameterised_leaves, resolve_schedule_head, uav_config
from uav_torchrl.envs import UAVEnvConfig
from uav_torchrl.envs import keys as K
from uav_torchrl.errors import check_bool, check_number, config_scope
from uav_torchrl.modules.hybrid import (
    KindAndParameters,
    ParameterizedDecoder,
    ParameterizedQNetwork,
    ParameterNetwork,
    pair_mask,
    schedule_structure,
)
from uav_torchrl.modules.networks import TensorModule
from uav_torchrl.objectives.pdqn import PDQNLoss

INDEX = "pdqn_index"  # the pair 2 b + q taken (int64 [*B])
PARAMETERS = "pdqn_parameters"  # every pair's (speed, turn) in [-1, 1] (float [*B, 2 K])
PAIR_MASK = "pair_mask"  # which pairs exist (bool [*B, K])


class PDQN(OffPolicyAgent):
    """The P-DQN baseline (``agent=pdqn``; ``agent=mpdqn`` sets ``multi_pass``).

    Args:
        env: the UAV env (its config sizes the pairs), or a gymnasium task with a
            parameterised action space (``Dict(kind=Discrete(K), parameter=Box(K P))``, e.g.
            ``uav_torchrl/Platform-v0``; :mod:`~uav_torchrl.agents.spaces`).
        parameter_cells, q_cells, activation: the networks' hidden widths and activation.
        multi_pass: MP-DQN's Q-network (one pass per pair).
        schedule_head, scorer_cells: ``per_sensor`` adds one shared MLP's score of SN ``b`` to
            the Q-values of both pairs that schedule ``b``; ``linear``: the paper's plain
            Q-network (:func:`~uav_torchrl.modules.hybrid.schedule_structure`); ``auto``:
            ``per_sensor`` on the UAV env, ``linear`` elsewhere.
        exploration: epsilon-greedy over the pairs (``eps_init``, ``eps_end``,
            ``annealing_frames``).
        parameter_noise: Gaussian noise on the parameters, the same three keys (its scale).
        loss: builds the loss (``agent/loss``,
            :class:`~uav_torchrl.objectives.pdqn.PDQNLoss` by default, or its options as a
            dict: ``loss_function``) with ``parameter_network``, ``q_network`` and ``gamma``;
            the agent then sets its ``action_index`` and ``parameters`` keys.
        gamma: discount of the TD target (and of the n-step rewards).
        q_lr, parameter_lr, max_grad_norm: Adam and gradient clipping.
        replay: :meth:`OffPolicyAgent._setup_replay`'s options.
        target: builds the target-network updater from the loss (``agent/target``).
        device: where the networks and the buffer live.
    """

    buffer_keys = (INDEX, PARAMETERS, K.SCHEDULE_MASK, ("next", K.SCHEDULE_MASK))

    def __init__(
        self, env: EnvBase, *, parameter_cells: list[int], q_cells: list[int],
        activation: str = "relu", multi_pass: bool = False, schedule_head: str = "auto",
        scorer_cells: list[int] = (64, 64), exploration: dict,
        parameter_noise: dict, loss: Callable[..., PDQNLoss] | dict, gamma: float = 0.99,
        q_lr: float = 1e-3, parameter_lr: float = 1e-4, max_grad_norm: float = 10.0,
        replay: dict, target: Callable[..., object], device: str | torch.device = "cpu",
    ) -> None:  # fmt: skip
        super().__init__()
        check_bool("multi_pass", multi_pass)
        for name, lr in (("q_lr", q_lr), ("parameter_lr", parameter_lr)):
            check_number(name, lr, 0.0, low_open=True, high_open=True)
        cfg = uav_config(env)
        obs_dim = env.observation_spec[K.OBSERVATION].shape[-1]
        name = "mpdqn" if multi_pass else "pdqn"
        kinds, per_kind, mask, decode = self._action_set(env, cfg, name, device)
        with config_scope("parameter_cells"):
            x_net = ParameterNetwork(obs_dim, kinds, parameter_cells, activation,
                                     params_per_action=per_kind, device=device)  # fmt: skip
        with config_scope("q_cells"):
            q_net = ParameterizedQNetwork(obs_dim, kinds, q_cells, activation,
                                          params_per_action=per_kind, multi_pass=multi_pass,
                                          device=device)  # fmt: skip
        head = resolve_schedule_head(schedule_head, env)
        if head == "per_sensor":
            q_net = schedule_structure(q_net, head, torch.arange(kinds) // 2, cfg.n_max,
                                       scorer_cells, device)  # fmt: skip
        noise = exploration_factory(parameter_noise, gaussian, "parameter_noise")
        self.noise = noise(spec=unit_box(kinds * per_kind, device), action_key=PARAMETERS,
                           device=device)  # fmt: skip
        mask_key = PAIR_MASK if mask else None
        explore = exploration_factory(exploration, egreedy, "exploration")
        self.egreedy = explore(spec=Categorical(kinds), action_key=INDEX,
                               action_mask_key=mask_key, device=device)  # fmt: skip
        self.exploration = (self.noise, self.egreedy)
        policy = TensorDictSequential(
            TensorModule(x_net, in_keys=[K.OBSERVATION], out_keys=[PARAMETERS]),
            self.noise,
            *mask,
            TensorModule(q_net, in_keys=[K.OBSERVATION, PARAMETERS], out_keys=["action_value"]),
            QValueModule(action_space="categorical", action_mask_key=mask_key,
                         out_keys=[INDEX, "action_value", "chosen_action_value"]),
            self.egreedy,
            decode,
        )  # fmt: skip
        self.loss = build_loss(loss, PDQNLoss, parameter_network=x_net, q_network=q_net,
                               gamma=gamma)  # fmt: skip
        self.loss.set_keys(action_index=INDEX, parameters=PARAMETERS)
        self.q_opt = torch.optim.Adam(q_net.parameters(), lr=q_lr, fused=True)
        self.parameter_opt = torch.optim.Adam(x_net.parameters(), lr=parameter_lr, fused=True)
        self._setup_learning(policy, target, max_grad_norm, replay, gamma, device)

    def _action_set(
        self, env: EnvBase, cfg: UAVEnvConfig | None, name: str, device: str | torch.device
    ) -> tuple[int, int, list[nn.Module], nn.Module]:
        """The discrete choices ``K``, the parameters of each, the module that masks the
        choices (none on a gymnasium task: ``cfg`` None) and the module that writes the env's
        action."""
        if cfg is None:  # Dict(kind=Discrete(K), parameter=Box(K P))
            kind_key, kinds, box = parameterised_leaves(env, name)
            self.buffer_keys = (INDEX, PARAMETERS)
            decoder = KindAndParameters(box.low.reshape(-1), box.high.reshape(-1)).to(device)
            decode = TensorModule(decoder, in_keys=[INDEX, PARAMETERS],
                                  out_keys=[kind_key, box.key])  # fmt: skip
            return kinds, box.size // kinds, [], decode
        mask = TensorModule(pair_mask, in_keys=[K.SCHEDULE_MASK], out_keys=[PAIR_MASK])
        decode = TensorModule(
            ParameterizedDecoder(cfg.max_speed, cfg.max_turn),
            in_keys=[INDEX, PARAMETERS],
            out_keys=[K.MOVE, K.SCHEDULE, K.OFFLOAD],
        )
        return 2 * (cfg.n_max + 1), 2, [mask], decode

    def learn(self, sample: TensorDictBase) -> dict[str, Tensor]:
        out = self.loss_outputs(sample)  # loss_value: the stored parameters; loss_actor holds Q
        self._optimize(out["loss_value"] + out["loss_actor"])
        return {k: out[k].detach() for k in ("loss_value", "loss_actor", "q_taken")}

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return {"q": self.q_opt, "parameter": self.parameter_opt}
