"""DDPG with the discrete actions relaxed to continuous outputs (paper V-A, Lillicrap et al.
2016): a deterministic actor writes one vector in ``[-1, 1]`` (move, a score per schedule value,
a score per offload value) that :class:`~uav_torchrl.modules.hybrid.RelaxedActionDecoder` turns
into the env's action by argmax; the critic scores (state, relaxed vector). TorchRL's
``DDPGLoss`` (target actor and critic), ``AdditiveGaussianModule`` exploration annealed over
frames, a soft or hard target update.

``discrete: gumbel`` (beyond the paper) replaces the scores by one-hot samples of a
Gumbel-softmax with a straight-through gradient
(:class:`~uav_torchrl.modules.hybrid.GumbelOneHot`): the critic then scores the action the env
gets, and the Gaussian noise goes on the move only.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictSequential
from torch import Tensor, nn
from torchrl.envs import EnvBase
from torchrl.objectives import DDPGLoss, ValueEstimators

from uav_torchrl.agents.offpolicy import (
    OffPolicyAgent,
    build_loss,
    exploration_factory,
    gaussian,
    unit_box,
)
from uav_torchrl.agents.spaces import box_leaf, resolve_schedule_head, uav_config, uav_only
from uav_torchrl.envs import keys as K
from uav_torchrl.errors import check_choice, check_number, check_widths, config_scope
from uav_torchrl.modules.hybrid import (
    GumbelOneHot,
    RelaxedActionDecoder,
    ScaleToBounds,
    schedule_structure,
)
from uav_torchrl.modules.networks import TensorModule, make_mlp
from uav_torchrl.modules.sensors import SensorScorer

RELAXED = "relaxed_action"  # the actor's vector in [-1, 1] (float [*B, 2 + (N_max + 1) + 2])
MOVE_UNIT = "move_unit"  # discrete: gumbel: the actor's move in [-1, 1] (float [*B, 2])
LOGITS = "discrete_logits"  # discrete: gumbel: schedule and offload logits (float [*B, N_max + 3])


class TanhMLP(nn.Module):
    """An MLP whose outputs are squashed into ``[-1, 1]``."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, x: Tensor) -> Tensor:
        return torch.tanh(self.net(x))


class MoveAndLogits(nn.Module):
    """``discrete: gumbel``'s actor: ``net(observation) [*B, 2 + n]`` split into the move in
    ``[-1, 1]^2`` (tanh) and the ``n`` raw logits of the discrete choices."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, observation: Tensor) -> tuple[Tensor, Tensor]:
        out = self.net(observation)
        return torch.tanh(out[..., :2]), out[..., 2:]


class StateActionMLP(nn.Module):
    """``Q(s, a)`` of an MLP on the concatenation.

    With a ``scorer`` (``critic_schedule_head: per_sensor``) the schedule entries
    ``a[..., schedules]`` (one-hot under ``discrete: gumbel``) leave the MLP's input, which
    keeps the move and offload, and enter as ``sum_b a_b g_b(s)``: SN ``b``'s entry weighting
    one shared MLP's score of SN ``b`` (:class:`~uav_torchrl.modules.SensorScorer`; schedule 0,
    the first entry, scores 0). The actor's gradient on schedule ``b`` is then ``g_b(s)``
    exactly, not an MLP's response to a one-hot input.
    """

    def __init__(self, net: nn.Module, scorer: nn.Module | None = None,
                 schedules: slice | None = None) -> None:  # fmt: skip
        super().__init__()
        self.net, self.scorer, self.schedules = net, scorer, schedules

    def forward(self, observation: Tensor, action: Tensor) -> Tensor:
        if self.scorer is None:
            return self.net(torch.cat([observation, action], -1))
        start, stop = self.schedules.start, self.schedules.stop
        rest = torch.cat([action[..., :start], action[..., stop:]], -1)
        scores = self.scorer(observation)  # [*B, N_max], SNs 1..N
        chosen = action[..., start + 1 : stop]
        q = self.net(torch.cat([observation, rest], -1))
        return q + (chosen * scores).sum(-1, keepdim=True)


class DDPG(OffPolicyAgent):
    """The DDPG baseline (``agent=ddpg``).

    Args:
        env: the UAV env (its config sizes the relaxed vector), or a gymnasium task with a
            ``Box`` action space (the actor's ``[-1, 1]`` vector scaled into its bounds;
            :mod:`~uav_torchrl.agents.spaces`).
        actor_cells, critic_cells, activation: the networks' hidden widths and activation.
        schedule_head, scorer_cells: ``per_sensor`` adds one shared MLP's score of SN ``b`` to
            the actor's score of schedule ``b`` (before the tanh); ``linear``: the paper's
            plain actor (:func:`~uav_torchrl.modules.hybrid.schedule_structure`); ``auto``:
            ``per_sensor`` on the UAV env, ``linear`` elsewhere.
        critic_schedule_head: ``per_sensor``: the schedule enters ``Q(s, a)`` as the score of
            each SN weighted by its schedule entry of ``a`` (:class:`StateActionMLP`; meant for
            ``discrete: gumbel``, whose entries are the one-hot schedule); ``linear``: the
            paper's critic, an MLP of the whole action.
        exploration: Gaussian noise on the relaxed vector, its scale annealed linearly from
            ``eps_init`` to ``eps_end`` over ``annealing_frames`` (the vector is clipped to
            ``[-1, 1]`` after the noise).
        discrete: ``argmax`` (the paper's: the critic scores the relaxed scores, the env gets
            their argmax) | ``gumbel`` (straight-through Gumbel-softmax one-hots, the noise on
            the move only). temperature: the Gumbel-softmax's.
        loss: builds the loss (``agent/loss``, TorchRL's ``DDPGLoss`` by default, or its
            options as a dict) with ``actor_network`` (writing the relaxed vector),
            ``value_network`` (reading it) and ``delay_actor=True``, ``delay_value=True`` (the
            target networks); the agent then sets a TD(0) estimator of ``gamma``.
        gamma: discount. actor_lr, critic_lr, max_grad_norm: Adam and gradient clipping.
        replay: :meth:`OffPolicyAgent._setup_replay`'s options.
        target: builds the target-network updater from the loss (``agent/target``).
        device: where the networks and the buffer live.
    """

    buffer_keys = (RELAXED,)

    def __init__(
        self, env: EnvBase, *, actor_cells: list[int], critic_cells: list[int],
        activation: str = "relu", schedule_head: str = "auto",
        scorer_cells: list[int] = (64, 64), critic_schedule_head: str = "linear",
        exploration: dict, discrete: str = "argmax",
        temperature: float = 1.0, loss: Callable[..., DDPGLoss] | dict, gamma: float = 0.99,
        actor_lr: float = 1e-4, critic_lr: float = 1e-3, max_grad_norm: float = 10.0,
        replay: dict, target: Callable[..., object], device: str | torch.device = "cpu",
    ) -> None:  # fmt: skip
        super().__init__()
        check_number("gamma", gamma, 0.0, 1.0)
        for name, lr in (("actor_lr", actor_lr), ("critic_lr", critic_lr)):
            check_number(name, lr, 0.0, low_open=True, high_open=True)
        check_choice("discrete", discrete, ("argmax", "gumbel"))
        cfg = uav_config(env)
        obs_dim = env.observation_spec[K.OBSERVATION].shape[-1]
        s = exploration_factory(exploration, gaussian, "exploration")
        head = resolve_schedule_head(schedule_head, env)  # linear on a gymnasium task
        check_choice("critic_schedule_head", critic_schedule_head, ("per_sensor", "linear"))
        if cfg is None:
            if critic_schedule_head != "linear":
                raise uav_only("critic_schedule_head", critic_schedule_head, "linear")
            policy, size = self._box_actor(env, obs_dim, actor_cells, activation, discrete, s,
                                           device)  # fmt: skip
            critic_net = StateActionMLP(self._mlp("critic_cells", obs_dim + size, critic_cells, 1,
                                                  activation, device))  # fmt: skip
        else:
            policy, size = self._uav_actor(cfg, obs_dim, actor_cells, activation, head,
                                           scorer_cells, discrete, temperature, s,
                                           device)  # fmt: skip
            critic_net = self._uav_critic(cfg, obs_dim, size, critic_cells, activation,
                                          critic_schedule_head, scorer_cells, device)  # fmt: skip
        self.value_network = TensorModule(critic_net, in_keys=[K.OBSERVATION, RELAXED],
                                          out_keys=["state_action_value"])  # fmt: skip
        self.exploration = (self.noise,)
        self.loss = build_loss(loss, DDPGLoss, actor_network=self.actor_network,
                               value_network=self.value_network, delay_actor=True,
                               delay_value=True)  # fmt: skip
        self.loss.make_value_estimator(ValueEstimators.TD0, gamma=gamma)
        self.actor_opt = torch.optim.Adam(self.actor_network.parameters(), lr=actor_lr,
                                          fused=True)  # fmt: skip
        self.critic_opt = torch.optim.Adam(critic_net.parameters(), lr=critic_lr, fused=True)
        self._setup_learning(policy, target, max_grad_norm, replay, gamma, device)

    @staticmethod
    def _mlp(field: str, inputs: int, cells: list[int], outputs: int, activation: str,
             device: str | torch.device) -> nn.Module:  # fmt: skip
        with config_scope(field):
            return make_mlp(inputs, cells, out_features=outputs, activation=activation,
                            device=device)  # fmt: skip

    def _tanh_actor(self, net: nn.Module, size: int, schedule: Callable[..., nn.Module],
                    decode: nn.Module, device: str | torch.device) -> nn.Module:  # fmt: skip
        """``net``'s vector squashed into ``[-1, 1]``, the Gaussian noise on it and ``decode``
        (the env's action from it): the acting policy."""
        self.actor_network = TensorModule(TanhMLP(net), in_keys=[K.OBSERVATION],
                                          out_keys=[RELAXED])  # fmt: skip
        self.noise = schedule(spec=unit_box(size, device), action_key=RELAXED, device=device)
        return TensorDictSequential(self.actor_network, self.noise, decode)

    def _box_actor(self, env: EnvBase, obs_dim: int, cells: list[int], activation: str,
                   discrete: str, schedule: Callable[..., nn.Module],
                   device: str | torch.device) -> tuple[nn.Module, int]:  # fmt: skip
        """A gymnasium ``Box`` task: the tanh actor's unit vector, the Gaussian noise on it, and
        its scaling into the task's bounds; returns the acting policy and the vector's size."""
        box = box_leaf(env, "ddpg")
        if discrete != "argmax":
            raise uav_only("discrete", discrete, "argmax")
        mlp = self._mlp("actor_cells", obs_dim, cells, box.size, activation, device)
        scale = TensorModule(ScaleToBounds(box.low, box.high).to(device), in_keys=[RELAXED],
                             out_keys=[box.key])  # fmt: skip
        return self._tanh_actor(mlp, box.size, schedule, scale, device), box.size

    def _uav_actor(self, cfg, obs_dim: int, cells: list[int], activation: str,
                   schedule_head: str, scorer_cells: list[int], discrete: str,
                   temperature: float, schedule: Callable[..., nn.Module],
                   device: str | torch.device) -> tuple[nn.Module, int]:  # fmt: skip
        """The UAV task's relaxed vector (``discrete``: its argmax or Gumbel one-hots), the
        noise and the decoder; returns the acting policy and the vector's size."""
        decoder = RelaxedActionDecoder(cfg.n_max, cfg.max_speed, cfg.max_turn)
        mlp = self._mlp("actor_cells", obs_dim, cells, decoder.size, activation, device)
        structured = schedule_structure(mlp, schedule_head, decoder.schedule_of(), cfg.n_max,
                                        scorer_cells, device)  # fmt: skip
        decode = TensorModule(decoder, in_keys=[RELAXED, K.SCHEDULE_MASK],
                              out_keys=[K.MOVE, K.SCHEDULE, K.OFFLOAD])  # fmt: skip
        if discrete == "argmax":
            return self._tanh_actor(structured, decoder.size, schedule, decode,
                                    device), decoder.size  # fmt: skip
        # gumbel: the loss's actor samples the one-hots too; the buffer keeps the masks for it
        head = TensorModule(MoveAndLogits(structured), in_keys=[K.OBSERVATION],
                            out_keys=[MOVE_UNIT, LOGITS])  # fmt: skip
        one_hot = TensorModule(GumbelOneHot(cfg.n_max, temperature),
                               in_keys=[MOVE_UNIT, LOGITS, K.SCHEDULE_MASK],
                               out_keys=[RELAXED])  # fmt: skip
        self.actor_network = TensorDictSequential(head, one_hot)
        self.noise = schedule(spec=unit_box(2, device), action_key=MOVE_UNIT, device=device)
        self.buffer_keys = (RELAXED, K.SCHEDULE_MASK, ("next", K.SCHEDULE_MASK))
        self.sample_ahead = False  # the loss draws Gumbel noise between the minibatches
        return TensorDictSequential(head, self.noise, one_hot, decode), decoder.size

    def _uav_critic(self, cfg, obs_dim: int, size: int, cells: list[int], activation: str,
                    head: str, scorer_cells: list[int], device: str | torch.device
                    ) -> StateActionMLP:  # fmt: skip
        """``Q(s, relaxed vector)``: the paper's MLP, or with ``head=per_sensor`` the schedule
        entered through each SN's score (:class:`StateActionMLP`)."""
        scorer, schedules, inputs = None, None, obs_dim + size
        if head == "per_sensor":
            scorer = SensorScorer(cfg.n_max, check_widths("scorer_cells", scorer_cells)).to(device)
            schedules = slice(2, 2 + cfg.n_max + 1)  # RelaxedActionDecoder's layout
            inputs -= cfg.n_max + 1
        return StateActionMLP(self._mlp("critic_cells", inputs, cells, 1, activation, device),
                              scorer, schedules)  # fmt: skip

    def learn(self, sample: TensorDictBase) -> dict[str, Tensor]:
        out = self.loss_outputs(sample)  # the actor's loss holds the critic; the target: detached
        self._optimize(out["loss_value"] + out["loss_actor"])
        return {k: out[k].detach() for k in ("loss_value", "loss_actor")}

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return {"actor": self.actor_opt, "critic": self.critic_opt}
