"""Episode metrics (SPEC section 3) and batched policy evaluation.

Metric names are a contract: ``cost``, ``avg_aoi``, ``avg_energy``, ``restoring_frac`` and
``return``; an evaluation reports each as ``{"mean", "std", "n"}`` over episodes.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Sequence

import torch
from tensordict import TensorDictBase
from tensordict.nn import ProbabilisticTensorDictModule, TensorDictModuleBase
from torchrl.envs import EnvBase, ExplorationType, set_exploration_type

from uav_torchrl.envs import keys as K

METRICS = ("cost", "avg_aoi", "avg_energy", "restoring_frac", "return")


def episode_metrics(rollout: TensorDictBase) -> dict[str, torch.Tensor]:
    """Per-episode metrics of a ``[E, T]`` rollout of whole UAV episodes; each value is ``[E]``.

    ``cost = -(sum of rewards)``, ``avg_aoi`` = mean of ``delta`` over existing SNs and slots,
    ``avg_energy`` = mean ``e_c`` per slot (J), ``restoring_frac`` = share of restoring slots.
    """
    nxt = rollout.get("next")
    ret = nxt.get(K.REWARD).sum((-2, -1))
    mask = nxt.get(K.SENSOR_MASK).float()
    aoi = nxt.get(K.AOI)
    return {
        "cost": -ret,
        "avg_aoi": (aoi * mask).sum((-2, -1)) / mask.sum((-2, -1)),
        "avg_energy": nxt.get(K.INFO_ENERGY).mean((-2, -1)),
        "restoring_frac": nxt.get(K.INFO_RESTORING).float().mean((-2, -1)),
        "return": ret,
    }


def first_episode_return(rollout: TensorDictBase) -> torch.Tensor:
    """Undiscounted return ``[E]`` of each row's first episode in a ``[E, T]`` rollout (the whole
    row when it never ends)."""
    nxt = rollout.get("next")
    done = nxt.get(K.DONE).float()
    before_end = (done.cumsum(-2) - done) == 0  # up to and including the first done step
    return (nxt.get(K.REWARD) * before_end).sum((-2, -1))


def rollout_metrics(rollout: TensorDictBase) -> dict[str, torch.Tensor]:
    """The UAV metrics when the rollout has the UAV state keys, else only ``return``."""
    if ("next", *K.AOI) in rollout.keys(True):
        return episode_metrics(rollout)
    return {"return": first_episode_return(rollout)}


def summarize(values: dict[str, torch.Tensor]) -> dict[str, dict[str, float]]:
    """``{"mean", "std", "n"}`` of each metric (sample std; 0 for a single episode)."""
    out = {}
    for name, v in values.items():
        v = v.double().flatten()
        n = v.numel()
        std = v.std().item() if n > 1 else 0.0
        out[name] = {"mean": v.mean().item(), "std": std if math.isfinite(std) else 0.0, "n": n}
    return out


@contextlib.contextmanager
def without_log_prob(policy: torch.nn.Module) -> Iterator[None]:
    """The policy's probabilistic modules (a ``ProbabilisticActor``'s) do not write the action's
    log-probability meanwhile: the on-policy losses read it, an evaluation does not (a fifth
    of a CADRL evaluation's time; the same actions)."""
    modules = [m for m in policy.modules()
               if isinstance(m, ProbabilisticTensorDictModule) and m.return_log_prob]  # fmt: skip
    for m in modules:
        m.return_log_prob = False
    try:
        yield
    finally:
        for m in modules:
            m.return_log_prob = True


@torch.no_grad()
def evaluate_episodes(
    env: EnvBase,
    policy: TensorDictModuleBase,
    episodes: int,
    max_steps: int,
    deterministic: bool = True,
) -> dict[str, torch.Tensor]:
    """Runs ``episodes`` whole episodes of ``max_steps`` slots, ``env.batch_size[0]`` at a time,
    and returns each metric per episode ``[episodes]`` (in the env's order).

    Args:
        env: a batched env; the UAV env's episodes last exactly ``max_steps`` slots, other envs'
            episodes at most ``max_steps`` steps (each row's first episode counts).
        policy: a TensorDict module writing the env's action keys.
        episodes: how many episodes to run (the last batch is cut to fit).
        max_steps: episode length ``T`` (the UAV env) or limit.
        deterministic: evaluate stochastic policies at their mode.
    """
    if episodes < 1:
        raise ValueError(f"eval.episodes={episodes} out of range: must be >= 1")
    batches: dict[str, list[torch.Tensor]] = {}
    done = 0
    exploration = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    with set_exploration_type(exploration), without_log_prob(policy):
        while done < episodes:
            rollout = env.rollout(max_steps, policy, break_when_any_done=False)
            for name, value in rollout_metrics(rollout).items():
                batches.setdefault(name, []).append(value[: episodes - done].cpu())
            done += min(env.batch_size[0], episodes - done)
    return {m: torch.cat(v) for m, v in batches.items()}


def evaluate_policy(
    env: EnvBase,
    policy: TensorDictModuleBase,
    episodes: int,
    max_steps: int,
    deterministic: bool = True,
) -> dict[str, dict[str, float]]:
    """:func:`evaluate_episodes` summarised: ``{metric: {"mean", "std", "n"}}``."""
    return summarize(evaluate_episodes(env, policy, episodes, max_steps, deterministic))


# Student's t quantile t_{0.975, n - 1} for n = 2..10 values (a 95% interval of the mean).
_T975 = {2: 12.706, 3: 4.303, 4: 3.182, 5: 2.776, 6: 2.571, 7: 2.447, 8: 2.365, 9: 2.306,
         10: 2.262}  # fmt: skip


def mean_ci(values: Sequence[float]) -> tuple[float, float]:
    """The mean of ``values`` and the half-width of its 95% interval (Student's t; the normal
    quantile 1.96 beyond 10 values; 0 for one value)."""
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, 0.0
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    return mean, _T975.get(n, 1.96) * sd / math.sqrt(n)


def format_table(rows: dict[str, dict[str, dict[str, float]]]) -> str:
    """A plain-text table, one row per named evaluation, ``mean ± std`` per metric."""
    names = [m for m in METRICS if any(m in r for r in rows.values())]
    width = max(len("policy"), *(len(k) for k in rows))
    lines = [f"{'policy':<{width}}  " + "  ".join(f"{m:>20}" for m in names)]
    for label, metrics in rows.items():
        cells = [
            f"{metrics[m]['mean']:>11.3f} ± {metrics[m]['std']:<6.3f}" if m in metrics else " " * 20
            for m in names
        ]
        lines.append(f"{label:<{width}}  " + "  ".join(cells))
    counts = sorted({s["n"] for r in rows.values() for s in r.values()})
    n = ", ".join(str(c) for c in counts)
    lines.append(f"mean ± standard deviation over the episodes of each row (n = {n})")
    return "\n".join(lines)


def evaluation_report(policy: str, episodes: int, metrics: dict, env_config: dict) -> dict:
    """The ``eval.json`` document: ``{"policy", "episodes", "metrics", "env"}``."""
    return {"policy": policy, "episodes": episodes, "metrics": metrics, "env": env_config}
