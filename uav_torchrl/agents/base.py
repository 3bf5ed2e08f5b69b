"""What the trainer asks of an agent (:class:`Agent`): one loop serves every agent, and each
agent says how it consumes what the collector gives it.

The loop (:class:`~uav_torchrl.training.experiment.Experiment`) is collect → ``update`` → log →
evaluate → checkpoint. An on-policy agent (CADRL) completes an iteration with every batch; a
meta-learner (MLCADRL) consumes several batches (its pre- and post-adaptation phases) per
iteration and returns ``None`` until the iteration is complete, so the trainer logs,
evaluates and checkpoints only between iterations.
"""

from __future__ import annotations

from typing import Any

from tensordict import TensorDictBase
from torch import nn
from torchrl.envs import EnvBase

from uav_torchrl.training.evaluation import evaluate_policy


class Agent(nn.Module):
    """Base class of the agents the trainer runs (``agent=...``).

    Subclasses set :attr:`policy` (the module the collector runs, sampling by default and
    acting at its mode under ``ExplorationType.DETERMINISTIC``) and implement :meth:`update`,
    :meth:`checkpoint_state` and :meth:`load_checkpoint_state`; the evaluation hooks have
    defaults.
    """

    # Frames the agent played in the training env before the collector started (a warm start's
    # demonstrations; they count in the run's budget) and that phase's metrics, logged at them.
    pretraining_frames: int = 0
    pretraining_metrics: dict[str, float] = {}  # noqa: RUF012 (read-only default)
    # Config keys of components that only training uses (CADRL's loss and optim): a checkpoint
    # is evaluated with None for them, so it evaluates where they cannot be imported.
    training_only: tuple[str, ...] = ()

    @property
    def policy(self) -> nn.Module:
        raise NotImplementedError

    @property
    def batches_per_iteration(self) -> int:
        """Collected batches an iteration consumes (1 for on-policy updates; an MLCADRL
        meta-iteration's phases)."""
        return 1

    @property
    def steers_env(self) -> bool:
        """Whether the agent sets the training env's tasks between batches (MLCADRL's
        meta-batches, domain randomisation): it needs the envs in its own process."""
        return False

    def compile_policy(self) -> bool:
        """``trainer.compile_policy=true``, once before the collector is built: compiles what the
        agent's collection runs and returns whether the collector should ``torch.compile``
        :attr:`policy` itself (the default: yes)."""
        return True

    def compile_update(self) -> bool:
        """``trainer.compile_update=true``, once after the agent is built: compiles the agent's
        gradient update where it has one to compile and returns whether it did (an agent that
        returns False makes the option an error naming it)."""
        return False

    def update(self, batch: TensorDictBase) -> dict[str, float] | None:
        """Consumes one collected batch ``[num_envs, frames_per_batch / num_envs]``; returns
        the iteration's metrics (``loss/...``, ``train/...``, ``time/...``) when the batch
        completes an iteration, else None."""
        raise NotImplementedError

    def setup_evaluation(self, env: EnvBase) -> None:
        """Prepares the trainer's evaluation env (e.g. its tasks) once, before any evaluation;
        the heuristics the train entry point compares with are scored on the same env."""

    def evaluate(self, env: EnvBase, episodes: int) -> dict[str, dict[str, float]]:
        """Deterministic evaluation on ``env`` (seeded by the caller): ``{metric: {"mean",
        "std", "n"}}`` (SPEC 3)."""
        return evaluate_policy(env, self.policy, episodes, env.max_episode_steps)

    def checkpoint_state(self) -> dict[str, Any]:
        raise NotImplementedError

    def load_checkpoint_state(self, state: dict[str, Any]) -> None:
        raise NotImplementedError
