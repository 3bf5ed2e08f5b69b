"""Plain-torch floors of the training parts that ``python -m uav_torchrl.bench train`` times:
the same arithmetic as the framework's part, on tensors, without TorchRL's or tensordict's
machinery (no TensorDict, no collector, no distribution objects), so that a part's ratio to its
floor is what the framework costs on top of the arithmetic.

- :func:`slot_loop`: ``T`` slots of the UAV env's C++ kernel with the random draws, the actions
  from ``act(observation, mask)``, outputs written into preallocated tensors.
- :func:`sample_heads`: the hybrid actor's sampling, written out: tanh-squashed Gaussian moves,
  masked categorical schedules, categorical offloads.
- :func:`gae_loop`: GAE by the backward recursion over the batch's ``T`` steps, the critic called
  on the observation tensors.
- :func:`critic_steps`: Adam regression steps of an MLP critic, gradients written out
  (:func:`~uav_torchrl.objectives.critic.mlp_gradients`) and one ``torch._fused_adam_`` call.
- :func:`forward_backward`: one forward+backward of the actor's network on a batch (a
  REINFORCE loss of its Gaussian and categorical outputs): the unit of the gradient steps'
  floors (TRPO's and MAML's passes).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor, nn
from torch.func import functional_call
from torch.optim.adam import adam

from uav_torchrl.envs import UAVDataCollectionEnv, slot_kernel
from uav_torchrl.objectives.critic import mlp_gradients

Act = Callable[[Tensor, Tensor], tuple[Tensor, Tensor, Tensor]]


def slot_loop(env: UAVDataCollectionEnv, act: Act, steps: int) -> dict[str, Tensor]:
    """``steps`` slots of ``env`` (``kernel="cpp"``, reset before) stepped by its C++ kernel
    with ``act``'s actions; returns the observations, actions and rewards ``[B, steps, ...]``
    (what training reads). An episode that ends starts again from the initial state."""
    b, horizon = env.num_envs, env.max_episode_steps
    state = env._state
    obs = torch.empty(b, steps, env.observation_spec["observation"].shape[-1])
    moves = torch.empty(b, steps, 2)
    discrete = torch.empty(b, steps, 2, dtype=torch.int64)
    rewards = torch.empty(b, steps, 1)
    observation = torch.zeros(b, obs.shape[-1])
    mask = env._schedule_mask
    for t in range(steps):
        move, schedule, offload = act(observation, mask)
        arrivals, uniforms = env._draw()
        state, reward, observation = slot_kernel.step(
            env._kernel_constants, env._task, state, move, schedule, offload, arrivals, uniforms
        )
        obs[:, t], moves[:, t], rewards[:, t] = observation, move, reward
        discrete[:, t, 0], discrete[:, t, 1] = schedule[:, 0], offload[:, 0]
        if t % horizon == horizon - 1:
            state = env._initial_state()
    env._state = state
    return {"observation": obs, "move": moves, "discrete": discrete, "reward": rewards}


def sample_heads(
    loc: Tensor, scale: Tensor, schedule_logits: Tensor, offload_logits: Tensor, mask: Tensor,
    low: Tensor, high: Tensor,
) -> tuple[Tensor, Tensor, Tensor]:  # fmt: skip
    """The hybrid actor's sample: ``low + (high - low) (tanh(loc + scale eps) + 1) / 2`` and one
    draw of each categorical (the schedule masked), ``[B, 2]``, ``[B, 1]``, ``[B, 1]``."""
    move = torch.tanh(loc + scale * torch.randn_like(loc))
    move = low + (high - low) * (move + 1) / 2
    logits = schedule_logits.masked_fill(~mask, -torch.inf)
    schedule = torch.multinomial(logits.softmax(-1), 1)
    offload = torch.multinomial(offload_logits.softmax(-1), 1)
    return move, schedule, offload


def mode_heads(
    loc: Tensor, schedule_logits: Tensor, offload_logits: Tensor, mask: Tensor, low: Tensor,
    high: Tensor,
) -> tuple[Tensor, Tensor, Tensor]:  # fmt: skip
    """The hybrid actor's deterministic action: the squashed mean and each categorical's mode."""
    move = low + (high - low) * (torch.tanh(loc) + 1) / 2
    schedule = schedule_logits.masked_fill(~mask, -torch.inf).argmax(-1, keepdim=True)
    return move, schedule, offload_logits.argmax(-1, keepdim=True)


def task_act(maml, policy, env: UAVDataCollectionEnv) -> Act:
    """The floor of MLCADRL's collection policy: the actor's network under each task's
    parameters (``policy``'s, ``[I]``), ``vmap``-ed and compiled, on the observation tensor
    ``[I K, D]``, its heads sampled by hand."""
    network = maml.actor.module[0].module[0].module
    prefix = "actor.module.0.module.0.module."
    params = {k.removeprefix(prefix): v for k, v in policy._params.items()}
    n_tasks = policy.num_tasks
    call = torch.compile(torch.vmap(lambda p, o: functional_call(network, p, (o,))),
                         dynamic=False)  # fmt: skip
    bounds = env.full_action_spec_unbatched["action", "move"]

    def act(observation, mask):
        with torch.no_grad():
            out = call(params, observation.reshape(n_tasks, -1, observation.shape[-1]))
        loc, scale, schedule, offload = (o.reshape(observation.shape[0], -1) for o in out)
        return sample_heads(loc, scale, schedule, offload, mask, bounds.low, bounds.high)

    return act


def gae_loop(critic: nn.Module, observation: Tensor, next_observation: Tensor, reward: Tensor,
             done: Tensor, gamma: float, lmbda: float) -> tuple[Tensor, Tensor]:  # fmt: skip
    """GAE advantages and value targets ``[B, T, 1]`` by the backward recursion, the critic
    called once on each of the two observation tensors ``[B, T, D]``."""
    with torch.no_grad():
        value, next_value = critic(observation), critic(next_observation)
        not_done = (~done).float()
        delta = reward + gamma * not_done * next_value - value
        advantage = torch.empty_like(delta)
        running = torch.zeros_like(delta[:, 0])
        for t in range(delta.shape[1] - 1, -1, -1):
            running = delta[:, t] + gamma * lmbda * not_done[:, t] * running
            advantage[:, t] = running
    return advantage, advantage + value


def critic_steps(net: nn.Module, state: dict[str, list[Tensor]], inputs: Tensor, target: Tensor,
                 minibatch_size: int, lr: float = 1e-3, fused: bool = True) -> None:  # fmt: skip
    """One epoch of Adam steps of an MLP critic over shuffled minibatches: the gradients written
    out and one fused Adam call a step, or torch's functional per-tensor Adam (``fused=False``,
    the arithmetic of ``torch.optim.Adam``'s default on the CPU); ``state``: ``exp_avg``,
    ``exp_avg_sq``, ``step`` lists (:func:`adam_state`)."""
    layers, params = list(net), list(net.parameters())
    order = torch.randperm(inputs.shape[0])
    with torch.no_grad():
        for x, y in zip(inputs[order].split(minibatch_size), target[order].split(minibatch_size),
                        strict=True):  # fmt: skip
            _, grads = mlp_gradients(layers, x, y, 1.0)
            if not fused:
                adam(params, grads, state["exp_avg"], state["exp_avg_sq"], [], state["step"],
                     foreach=False, amsgrad=False, beta1=0.9, beta2=0.999, lr=lr,
                     weight_decay=0.0, eps=1e-8, maximize=False)  # fmt: skip
                continue
            torch._foreach_add_(state["step"], 1)
            torch._fused_adam_(params, grads, state["exp_avg"], state["exp_avg_sq"], [],
                               state["step"], amsgrad=False, lr=lr, beta1=0.9, beta2=0.999,
                               weight_decay=0.0, eps=1e-8, maximize=False, grad_scale=None,
                               found_inf=None)  # fmt: skip


def adam_state(net: nn.Module) -> dict[str, list[Tensor]]:
    """Fresh Adam moments and step counts of ``net``'s parameters (for :func:`critic_steps`)."""
    params = list(net.parameters())
    return {"exp_avg": [torch.zeros_like(p) for p in params],
            "exp_avg_sq": [torch.zeros_like(p) for p in params],
            "step": [torch.zeros(()) for _ in params]}  # fmt: skip


def forward_backward(network: nn.Module, observation: Tensor, move: Tensor, schedule: Tensor,
                     offload: Tensor, advantage: Tensor) -> None:  # fmt: skip
    """One forward+backward of the actor's ``network`` on a batch: the REINFORCE loss
    ``-mean(A log pi(a | s))`` of a Gaussian move (pre-squash) and two categoricals, its
    gradient in every parameter."""
    loc, scale, schedule_logits, offload_logits = network(observation)
    log_prob = torch.distributions.Normal(loc, scale).log_prob(move).sum(-1)
    log_prob = log_prob + schedule_logits.log_softmax(-1).gather(-1, schedule).squeeze(-1)
    log_prob = log_prob + offload_logits.log_softmax(-1).gather(-1, offload).squeeze(-1)
    params = [p for p in network.parameters() if p.requires_grad]
    torch.autograd.grad(-(advantage * log_prob).mean(), params, allow_unused=True)
