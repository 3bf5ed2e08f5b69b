"""An actor under per-task parameters (MAML): the meta-parameters as a TensorDict, the actor's
distribution under a stacked ``[I]`` TensorDict of per-task parameters on a ``[I, M]`` batch,
vectorised over tasks with ``torch.vmap`` (or a loop), and :class:`TaskPolicy`, the collection
policy that evaluates every task's parameters on its own envs in one call per step.

Only the network runs under ``vmap`` (``functional_call`` of the actor's distribution-parameter
module); the distribution is built on the stacked outputs ``[I, M]`` outside it, so sampling,
log-probabilities and KLs are the actor's own, with no batching rules needed.
"""

from __future__ import annotations

import torch
import torch.distributions as D
from tensordict import NestedKey, TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import Tensor, nn
from torch.func import functional_call

from uav_torchrl.modules.networks import sampling
from uav_torchrl.objectives.heads import head_log_probs


class _DistParams(nn.Module):
    """The actor's distribution parameters as a module's ``forward``, for ``functional_call``."""

    def __init__(self, actor: nn.Module) -> None:
        super().__init__()
        self.actor = actor

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        return self.actor.get_dist_params(td)


class TaskActor:
    """An actor built by :func:`~uav_torchrl.modules.make_actor` (every head option, the
    per-sensor scorer included), evaluated under per-task parameters.

    Args:
        actor: the actor; its parameters are the meta-parameters.
        vectorize: one ``vmap``-ed call over the tasks (default), or a loop over them.

    Keys: the batch ``[I, M]`` carries the actor's inputs (``"observation"``,
    ``"schedule_mask"``) and, for log-probabilities, the action leaves.
    """

    def __init__(self, actor: nn.Module, vectorize: bool = True) -> None:
        self.actor, self.vectorize = actor, vectorize
        self._module = _DistParams(actor)
        self._vmapped = torch.vmap(self._call, in_dims=(0, 0))
        self._without_grad = self._vmapped  # see compile_without_grad
        produced = {k if isinstance(k, str) else k[0] for k in actor.out_keys}
        self.in_keys: list[NestedKey] = [k for k in actor.in_keys if k not in produced]
        self.action_key = "action"

    def meta_parameters(self) -> TensorDict:
        """The actor's trainable parameters, ``{name: Parameter}`` (storage shared with the
        actor: an in-place update of one is an update of the other)."""
        params = {n: p for n, p in self._module.named_parameters() if p.requires_grad}
        return TensorDict(params, batch_size=[])

    def compile_without_grad(self) -> None:
        """``torch.compile`` the vectorised forward for the calls made without gradients
        (sampling, evaluation, the outer step's line search): about twice as fast at the paper's
        sizes; the same values up to the last bit of some outputs (Inductor fuses the bias
        additions differently), so a run's trajectories differ from an eager run's, with the
        effect on learning measured in docs/results.md. Each batch shape compiles once (10-20
        s). The differentiable calls stay eager (double backward)."""
        if self.vectorize:
            self._without_grad = torch.compile(self._vmapped, dynamic=False)

    def dist_params(self, params: TensorDictBase, td: TensorDictBase) -> TensorDictBase:
        """The distribution parameters ``[I, M]`` of task ``i``'s parameters ``params[i]`` on
        its rows ``td[i]``; differentiable in ``params``."""
        inputs = td.select(*self.in_keys)
        if self.vectorize:
            call = self._vmapped if torch.is_grad_enabled() else self._without_grad
            return call(params.to_dict(), inputs)
        return torch.stack([self._call(params[i].to_dict(), inputs[i])
                            for i in range(td.batch_size[0])])  # fmt: skip

    def _call(self, params: dict[str, Tensor], inputs: TensorDictBase) -> TensorDictBase:
        return functional_call(self._module, params, (inputs,))

    def dist(self, params: TensorDictBase, td: TensorDictBase) -> D.Distribution:
        """The policy of every task on its rows: a distribution of batch shape ``[I, M]``."""
        return self.actor.build_dist_from_params(self.dist_params(params, td))

    def log_probs(self, dist: D.Distribution, td: TensorDictBase) -> dict[str, Tensor]:
        """Per-head log-probability ``[I, M]`` of the batch's actions (their sum is the
        policy's)."""
        return head_log_probs(dist, td, self.action_key)


class TaskPolicy(TensorDictModuleBase):
    """The collection policy of a batch of tasks: env ``b`` of a batch ``[B]`` belongs to task
    ``b // (B / I)`` and acts with that task's parameters; all tasks in one call per step.

    Samples by default and acts at each head's mode under ``ExplorationType.DETERMINISTIC``;
    writes the action leaves. Not their log-probabilities: MLCADRL takes them from the per-task
    parameters (the inner loss) and from the frozen policy before the outer step, never from
    collection, and they cost a tenth of a step.

    Args:
        task_actor: the actor under per-task parameters.
        params: the per-task parameters ``[I]`` to start with (see :meth:`set_params`).
    """

    def __init__(self, task_actor: TaskActor, params: TensorDictBase) -> None:
        super().__init__()
        self.task_actor = task_actor
        self.actor = task_actor.actor  # a submodule, so .to() and state follow it
        self.in_keys = list(task_actor.in_keys)
        self.out_keys = list(task_actor.actor.dist_sample_keys)
        self._params = params

    def set_params(self, params: TensorDictBase) -> None:
        """The per-task parameters ``[I]`` the next steps act with (detached)."""
        self._params = params.detach()

    @property
    def num_tasks(self) -> int:
        return self._params.batch_size[0]

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        batch = tensordict.batch_size
        n, tasks = batch.numel(), self.num_tasks
        if len(batch) != 1 or n % tasks:
            raise ValueError(f"TaskPolicy: batch {list(batch)} is not [B] with B a multiple of "
                             f"the {tasks} tasks")  # fmt: skip
        rows = tensordict.select(*self.in_keys).reshape(tasks, n // tasks)
        dist = self.task_actor.dist(self._params, rows)
        sample = dist.sample() if sampling() else dist.deterministic_sample
        return tensordict.update(sample.reshape(n))
