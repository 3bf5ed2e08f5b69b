"""A warm start from a heuristic (beyond the paper; ``agent.warm_start``): the AoI heuristic plays
whole episodes in the training env, the actor is cloned from its actions (behaviour cloning) and
the critic regressed on its discounted returns; reinforcement learning then fine-tunes both.

The demonstrations are training frames: they come from the training env's own random stream, so
the run's frame budget counts them (``Agent.pretraining_frames``) and the collector goes on from
where they left the stream.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import torch
from tensordict import TensorDictBase
from torch import Tensor, nn

from uav_torchrl.agents.heuristics import greedy_module
from uav_torchrl.agents.planner import MAX_PLANNER_SEED, TEACHER_SEED_OFFSET, LookaheadPlanner
from uav_torchrl.envs import UAVDataCollectionEnv
from uav_torchrl.envs import keys as K
from uav_torchrl.errors import ConfigError, check_number, config_scope
from uav_torchrl.modules.networks import ContinuousHead, PolicyNetwork
from uav_torchrl.objectives import fit_critic
from uav_torchrl.objectives.heads import head_log_probs, policy_heads

# The heuristic's and the planner's options a warm start takes (the planner's base policy is
# the heuristic).
HEURISTIC_OPTIONS = ("speed", "cruise", "schedule")
PLANNER_OPTIONS = ("horizon", "samples", "targets", "uploads", "speeds")
# What the cloned actor reads and the heuristic's actions it is fitted to.
_KEYS = [K.OBSERVATION, K.SCHEDULE_MASK, K.MOVE, K.SCHEDULE, K.OFFLOAD]


def discounted_returns(reward: Tensor, gamma: float) -> Tensor:
    """``G_t = r_t + gamma G_{t+1}`` of whole episodes ``[B, T, 1]`` (0 after the last slot)."""
    out = torch.empty_like(reward)
    running = torch.zeros_like(reward[:, 0])
    for t in range(reward.shape[1] - 1, -1, -1):
        running = reward[:, t] + gamma * running
        out[:, t] = running
    return out


def demonstrations(env: UAVDataCollectionEnv, policy: nn.Module, episodes: int, gamma: float,
                   before_round: Callable[[], None] | None = None,
                   ) -> tuple[TensorDictBase, Tensor]:  # fmt: skip
    """At least ``episodes`` whole episodes of ``policy`` in ``env`` (rounds of ``B``), flat
    ``[E T]``, with their discounted returns ``"return_to_go"`` ``[E T, 1]``, and each
    episode's cost ``[E]``; ``before_round`` is called before each round (e.g. to set the envs'
    next tasks)."""
    rounds, costs = [], []
    for _ in range(-(-episodes // env.num_envs)):
        if before_round is not None:
            before_round()
        with torch.no_grad():
            rollout = env.rollout(env.max_episode_steps, policy, break_when_any_done=False)
        returns = discounted_returns(rollout.get(("next", K.REWARD)), gamma)
        rounds.append(rollout.select(*_KEYS).set("return_to_go", returns))
        costs.append(-rollout.get(("next", K.REWARD)).sum((-2, -1)))
    return torch.cat(rounds).reshape(-1), torch.cat(costs)


def _options(field: str, given: dict, allowed: tuple[str, ...], policy: str) -> dict:
    """``given`` as a plain dict; a key outside ``allowed`` is a :class:`ConfigError`."""
    unknown = sorted(set(given) - set(allowed))
    if unknown:
        raise ConfigError(field, unknown, f"{', '.join(allowed)} (those of policy={policy})",
                          "names unknown options")  # fmt: skip
    return dict(given)


def run_warm_start(agent, options: dict, actor: nn.Module, critic: nn.Module, env, gamma: float,
                   before_round: Callable[[], None] | None = None) -> None:  # fmt: skip
    """Runs :class:`HeuristicWarmStart` of ``options`` (errors named ``warm_start.<field>``) on
    an agent's ``actor`` and ``critic`` and records its frames and metrics on ``agent``
    (:attr:`~uav_torchrl.agents.base.Agent.pretraining_frames`)."""
    with config_scope("warm_start"):
        metrics = HeuristicWarmStart(**options)(actor, critic, env, gamma, before_round)
    agent.pretraining_metrics = metrics
    agent.pretraining_frames = int(metrics["warm_start/frames"])


class HeuristicWarmStart:
    """Behaviour cloning of the CADRL actor, and Monte-Carlo regression of its critic, on the
    demonstrations of a heuristic.

    Args:
        heuristic: the AoI heuristic's options (``speed``, ``cruise``, ``schedule`` of
            :func:`~uav_torchrl.agents.heuristics.greedy_policy`; ``policy=greedy_gain``'s by
            default in ``agent=cadrl_warm``).
        planner: None: clone the heuristic; else the options of the planner
            (:class:`~uav_torchrl.agents.planner.LookaheadPlanner`: ``horizon``, ``samples``,
            ``targets``, ``uploads``, ``speeds``) to clone instead, whose base policy is the
            heuristic (``agent/warm_start=planner``: policy distillation).
        seed: the run's seed; a planner's lookahead draws from ``seed + TEACHER_SEED_OFFSET +
            LOOKAHEAD_SEED_OFFSET``, never an evaluation planner's stream.
        episodes: demonstration episodes (at least; rounds of the env's batch).
        epochs: passes of Adam over the demonstrations, for the actor and for the critic.
        lr: Adam's learning rate.
        minibatch_size: rows per Adam step.
        move_weight: weight of the move's squared error (in half-widths of the box) beside the
            discrete heads' negative log-likelihood.
        move_scale: the move head's std (pre-tanh) after cloning: the exploration that RL
            fine-tuning starts from (cloning a deterministic heuristic would shrink it to 0).
    """

    def __init__(self, heuristic: dict | None = None, planner: dict | None = None,
                 seed: int = 0, episodes: int = 200, epochs: int = 10, lr: float = 1e-3,
                 minibatch_size: int = 256, move_weight: float = 1.0,
                 move_scale: float = 0.3) -> None:  # fmt: skip
        check_number("episodes", episodes, 1, integer=True)
        check_number("epochs", epochs, 1, integer=True)
        check_number("lr", lr, 0.0, low_open=True, high_open=True)
        check_number("minibatch_size", minibatch_size, 1, integer=True)
        check_number("move_weight", move_weight, 0.0, high_open=True)
        check_number("move_scale", move_scale, 0.0, low_open=True, high_open=True)
        self.heuristic = _options("heuristic", heuristic or {}, HEURISTIC_OPTIONS, "greedy")
        self.planner = (
            None if planner is None else _options("planner", planner, PLANNER_OPTIONS, "planner")
        )
        check_number("seed", seed, 0, MAX_PLANNER_SEED - TEACHER_SEED_OFFSET - 1, integer=True)
        self.seed, self.episodes, self.epochs, self.lr = seed, episodes, epochs, lr
        self.minibatch_size, self.move_weight = minibatch_size, move_weight
        self.move_scale = move_scale

    def __call__(self, actor: nn.Module, critic: nn.Module, env, gamma: float,
                 before_round: Callable[[], None] | None = None) -> dict[str, float]:  # fmt: skip
        """Clones ``actor`` and fits ``critic`` on demonstrations played in ``env``
        (:func:`demonstrations`); returns ``warm_start/...`` metrics (``frames`` among them)."""
        if not isinstance(env, UAVDataCollectionEnv):
            raise ValueError("agent.warm_start clones a heuristic of the UAV env (env=uav)")
        start = time.perf_counter()
        demos, costs = demonstrations(env, self._teacher(env), self.episodes, gamma,
                                      before_round)  # fmt: skip
        metrics = self._clone(actor, demos, env)
        metrics["warm_start/teacher_cost"] = costs.mean().item()
        obs, target = demos.get(K.OBSERVATION), demos.get("return_to_go")
        optimizer = torch.optim.Adam(critic.parameters(), lr=self.lr)
        fitted = fit_critic(critic.module, optimizer, obs, target, self.epochs, self.minibatch_size)
        metrics["warm_start/explained_variance"] = fitted["loss/explained_variance"]
        metrics["warm_start/frames"] = float(demos.numel())
        metrics["warm_start/seconds"] = time.perf_counter() - start
        return metrics

    def _teacher(self, env: UAVDataCollectionEnv) -> nn.Module:
        """The heuristic, or the planner over it (its base policy and the candidates' upload
        rule are the heuristic's speed and scheduler)."""
        with config_scope("heuristic"):
            heuristic = greedy_module(env, **self.heuristic)
        if self.planner is None:
            return heuristic
        rule = heuristic.module
        with config_scope("planner"):
            return LookaheadPlanner(env, **self.planner, base_speed=rule.speed,
                                    schedule=rule.schedule,
                                    seed=self.seed + TEACHER_SEED_OFFSET)  # fmt: skip

    def _clone(self, actor: nn.Module, demos: TensorDictBase, env) -> dict[str, float]:
        spec = env.full_action_spec_unbatched[K.MOVE]
        low, high = spec.space.low.to(demos.device), spec.space.high.to(demos.device)
        centre, half = (high + low) / 2, (high - low) / 2
        params = [p for p in actor.parameters() if p.requires_grad]
        optimizer = torch.optim.Adam(params, lr=self.lr)
        for _ in range(self.epochs):
            for idx in torch.randperm(demos.numel(), device=demos.device).split(
                self.minibatch_size
            ):
                loss = self._loss(actor, demos[idx], centre, half)[0]
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
        self._set_move_scale(actor)
        with torch.no_grad():
            loss, fit = self._loss(actor, demos, centre, half)
        return {"warm_start/loss": float(loss), **fit}

    def _loss(self, actor: nn.Module, batch: TensorDictBase, centre: Tensor,
              half: Tensor) -> tuple[Tensor, dict[str, float]]:  # fmt: skip
        dist = actor.get_dist(batch)
        lp = head_log_probs(dist, batch)
        heads = policy_heads(dist)
        move = (heads["move"].deterministic_sample - centre) / half
        move_err = (move - (batch.get(K.MOVE) - centre) / half).pow(2).sum(-1)
        loss = -(lp["schedule"] + lp["offload"]).mean() + self.move_weight * move_err.mean()
        with torch.no_grad():
            fit = {
                f"warm_start/{name}_accuracy": float(
                    (heads[name].logits.argmax(-1) == batch.get(key)).float().mean()
                )
                for name, key in (("schedule", K.SCHEDULE), ("offload", K.OFFLOAD))
            }
            fit["warm_start/move_rmse"] = float(move_err.mean().sqrt())
        return loss, fit

    def _set_move_scale(self, actor: nn.Module) -> None:
        """Sets the log-std of the actor's continuous heads (a ``log_scale`` parameter of each,
        as :class:`~uav_torchrl.modules.networks.GaussianParams` with ``scale=param`` has)."""
        scales = [
            getattr(net.outputs[h.name], "log_scale", None)
            for net in actor.modules() if isinstance(net, PolicyNetwork)
            for h in net.heads if isinstance(h, ContinuousHead)
        ]  # fmt: skip
        if not scales or not all(isinstance(p, nn.Parameter) for p in scales):
            raise ValueError(
                "agent.warm_start sets the move's std after cloning: it needs continuous heads "
                "with a state-independent log-std parameter named log_scale "
                "(agent.actor.heads.continuous.scale=param, the default)"
            )
        with torch.no_grad():
            for p in scales:
                p.fill_(math.log(self.move_scale))
