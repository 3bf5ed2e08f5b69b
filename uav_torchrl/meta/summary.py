"""The meta-test's statistics and its comparison table.

The unit of the meta-test is the held-out task: each task's cost is the mean over its
evaluation episodes (and the adaptation repeats), and every interval is the 95% interval of the
mean over the tasks (Student's t, :func:`~uav_torchrl.training.evaluation.mean_ci`); a change
(``k`` against ``k = 0``, a method against the tuned heuristic) is paired task by task. The
episodes of one task share its layout, so counting them as independent would narrow the
interval by about ``sqrt(episodes)``.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path

import torch

from uav_torchrl.envs import Task
from uav_torchrl.errors import ConfigError
from uav_torchrl.training.evaluation import mean_ci, summarize

REFERENCE = "greedy_tuned"  # the heuristic every method is paired with (agents/heuristics.py)
HEURISTICS = ("greedy_tuned", "greedy_gain", "planner", "greedy", "random")  # those played
SAME = ("seed", "episodes", "deterministic", "tasks")  # what compared meta-tests must share


def task_means(costs: Sequence[float], n_tasks: int) -> list[float]:
    """Each task's mean cost ``[I]`` from per-episode costs ``[I E]`` (task ``i`` on
    episodes ``i E .. i E + E - 1``, the layout of :func:`~uav_torchrl.meta.adaptation.per_env`)."""
    return torch.tensor(costs, dtype=torch.float64).reshape(n_tasks, -1).mean(-1).tolist()


def interval(values: Sequence[float]) -> dict[str, float]:
    """``{"mean", "ci95", "n"}``: the mean of ``values`` and its 95% half-width."""
    mean, half = mean_ci(list(values))
    return {"mean": mean, "ci95": half, "n": len(values)}


def paired(before: Sequence[float], after: Sequence[float]) -> dict[str, float]:
    """:func:`interval` of ``after_i - before_i``."""
    return interval([b - a for a, b in zip(before, after, strict=True)])


def step_entry(step: int, frames: int, repeats: list[list[float]], n_tasks: int,
               start: list[float], reference: list[float]) -> dict:  # fmt: skip
    """One ``k`` of the report: ``cost`` over every episode and repeat (SPEC 3), ``per_task``
    ``[I]`` (mean over episodes and repeats), ``over_tasks``, ``change`` (against the
    per-task costs ``start`` of ``k = 0``), ``vs_greedy_tuned`` (against ``reference``) and
    ``repeats`` (each repeat's mean over the tasks).

    Args:
        repeats: ``[R][I E]`` each repeat's per-episode costs.
    """
    per_repeat = [task_means(costs, n_tasks) for costs in repeats]
    per_task = torch.tensor(per_repeat, dtype=torch.float64).mean(0).tolist()
    played = torch.tensor([c for costs in repeats for c in costs])
    return {
        "step": step, "frames": frames, "cost": summarize({"cost": played})["cost"],
        "per_task": per_task, "over_tasks": interval(per_task),
        "change": paired(start, per_task), "vs_greedy_tuned": paired(reference, per_task),
        "repeats": [sum(r) / n_tasks for r in per_repeat],
    }  # fmt: skip


def heuristic_entry(costs: torch.Tensor, n_tasks: int) -> dict:
    """A heuristic's ``cost`` over episodes, ``per_task`` and ``over_tasks``."""
    per_task = task_means(costs.tolist(), n_tasks)
    return {"cost": summarize({"cost": costs})["cost"], "per_task": per_task,
            "over_tasks": interval(per_task)}  # fmt: skip


def task_hash(tasks: Task) -> str:
    """A short fingerprint of the held-out tasks (layouts and rates), to check that compared
    meta-tests played the same tasks."""
    parts = [tasks.positions, tasks.mask.double(), tasks.sample_rate, tasks.solar_prob]
    values = torch.cat([p.detach().double().cpu().reshape(-1) for p in parts])
    return hashlib.sha1(values.numpy().tobytes()).hexdigest()[:12]


def check_comparable(reports: dict[str, dict]) -> None:
    """Raises a :class:`ConfigError` (field ``meta_test.compare``) unless every report has the
    per-task results and the same held-out tasks and episodes as the first."""
    (first_name, first), *rest = reports.items()
    for name, report in reports.items():
        if "protocol" not in report:
            allowed = "meta_test.json files with per-task results (rerun their meta-test)"
            raise ConfigError("meta_test.compare", name, allowed, "is of an older format")
    for name, report in rest:
        for key in SAME:
            if report["protocol"][key] != first["protocol"][key]:
                raise ConfigError("meta_test.compare", name, f"meta-tests of {first_name}'s "
                                  f"held-out tasks and episodes ({key}: "
                                  f"{report['protocol'][key]!r} against "
                                  f"{first['protocol'][key]!r})", "does not fit")  # fmt: skip


def _cell(stat: dict[str, float]) -> str:
    return f"{stat['mean']:.1f} ± {stat['ci95']:.1f}"


def table(reports: dict[str, dict]) -> str:
    """A markdown table of meta-test reports (``{label: meta_test.json}``) on the same tasks:
    per method the cost after each ``k``, the change at its last ``k`` and the difference from
    the tuned heuristic at ``k = 0`` and the last ``k`` (each the mean and 95% interval over
    the tasks); then the heuristics of the first report (the same episodes)."""
    check_comparable(reports)
    steps = max(len(r["steps"]) for r in reports.values())
    head = ["method", *(f"k = {k}" for k in range(steps)), "change at last k",
            f"- {REFERENCE} at k = 0", f"- {REFERENCE} at last k"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|---" + "|---:" * (len(head) - 1) + "|"]
    for label, report in reports.items():
        curve, last = report["steps"], report["steps"][-1]
        cells = [_cell(s["over_tasks"]) for s in curve] + [""] * (steps - len(curve))
        cells += [_cell(last["change"]), _cell(curve[0]["vs_greedy_tuned"]),
                  _cell(last["vs_greedy_tuned"])]  # fmt: skip
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    first = next(iter(reports.values()))
    for name in (h for h in HEURISTICS if h in first["heuristics"]):
        entry = first["heuristics"][name]
        label = f"{name} ({entry['speed']:g} m/s)" if "speed" in entry else name
        cells = [_cell(entry["over_tasks"]), *[""] * (len(head) - 2)]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    p = first["protocol"]
    lines.append(f"\nMean ± 95% interval over the {p['count']} held-out tasks (each task: the mean "
                 f"of its {p['episodes']} episodes and the {p['adapt_seeds']} adaptation repeats; "
                 f"{'deterministic' if p['deterministic'] else 'sampled'} evaluation, seed "
                 f"{p['seed']}); changes and differences paired task by task.")  # fmt: skip
    return "\n".join(lines)


def labels(paths: Sequence[Path], reports: Sequence[dict]) -> list[str]:
    """Each report's method and inner step size, with its file's folder when two share both."""
    names = [f"{r['method']} (alpha {r['protocol']['alpha']:g})" for r in reports]
    return [n if names.count(n) == 1 else f"{n}, {p.parent.name}"
            for n, p in zip(names, paths, strict=True)]  # fmt: skip
