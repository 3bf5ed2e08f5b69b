"""The meta-test against the meta-training budget (issue 30): how a method's cost on the held-out
tasks, before adaptation and after its inner steps, moves with the budget it was trained at.

A point is a label, a budget and the ``meta_test.json`` of each training seed's checkpoint at
that budget (``trainer.keep_checkpoints``), all meta-tests of the same held-out tasks and
episodes (:func:`~uav_torchrl.meta.summary.check_comparable`). Per point: the cost at ``k = 0``,
``k = 1`` and the last ``k``, the adaptation gain (last ``k`` less ``k = 0``) and the difference
from the tuned heuristic at the last ``k``, each the mean over the training seeds with its 95%
interval over them (Student's t); a point of one seed gets its interval over the held-out
tasks instead, and says so (``n = 1, over tasks``). The heuristics and the planner played the
same episodes in every report: their costs are drawn as horizontal lines.
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from uav_torchrl.meta.summary import HEURISTICS, REFERENCE, check_comparable
from uav_torchrl.training.evaluation import mean_ci

# the curve's quantities: (name, the report's step, its field)
QUANTITIES = (("k = 0", 0, "over_tasks"), ("k = 1", 1, "over_tasks"),
              ("last k", -1, "over_tasks"), ("gain", -1, "change"),
              (f"- {REFERENCE}", -1, "vs_greedy_tuned"))  # fmt: skip


def point(reports: list[dict]) -> dict[str, dict[str, float]]:
    """The quantities of one point (:data:`QUANTITIES`) from its seeds' reports: ``{name:
    {"mean", "ci95", "n", "over": "seeds" | "tasks"}}``."""
    out = {}
    for name, step, field in QUANTITIES:
        stats = [r["steps"][step][field] for r in reports]
        if len(stats) == 1:
            out[name] = {"mean": stats[0]["mean"], "ci95": stats[0]["ci95"], "n": 1,
                         "over": "tasks"}  # fmt: skip
            continue
        mean, half = mean_ci([s["mean"] for s in stats])
        out[name] = {"mean": mean, "ci95": half, "n": len(stats), "over": "seeds"}
    return out


def gather(points: dict[str, dict[float, list[Path]]]) -> tuple[dict, dict[str, float]]:
    """``({label: {budget: point}}, {heuristic: cost})`` from ``{label: {budget: [json]}}``;
    the heuristics' costs are the first report's that played each (the same episodes)."""
    loaded = {label: {b: [json.loads(p.read_text()) for p in paths]
                      for b, paths in sorted(budgets.items())}
              for label, budgets in points.items()}  # fmt: skip
    named = {f"{label}@{b:g}#{i}": r for label, budgets in loaded.items()
             for b, reports in budgets.items() for i, r in enumerate(reports)}  # fmt: skip
    check_comparable(named)
    heuristics: dict[str, float] = {}
    for report in named.values():
        for h in HEURISTICS:
            if h in report["heuristics"] and h not in heuristics:
                heuristics[h] = report["heuristics"][h]["over_tasks"]["mean"]
    curves = {label: {b: point(reports) for b, reports in budgets.items()}
              for label, budgets in loaded.items()}  # fmt: skip
    return curves, heuristics


def table(curves: dict, heuristics: dict[str, float]) -> str:
    """The points as a markdown table, one row a (label, budget), then the heuristics."""
    head = ["method", "budget", "n", *(name for name, _, _ in QUANTITIES)]
    lines = ["| " + " | ".join(head) + " |", "|---|---:|---|" + "---:|" * len(QUANTITIES)]
    for label, budgets in curves.items():
        for budget, p in budgets.items():
            first = next(iter(p.values()))
            n = f"{first['n']}" + (" (over tasks)" if first["over"] == "tasks" else "")
            cells = [f"{p[name]['mean']:.1f} ± {p[name]['ci95']:.1f}" for name, _, _ in QUANTITIES]
            lines.append(f"| {label} | {budget:g} | {n} | " + " | ".join(cells) + " |")
    for h, cost in heuristics.items():
        lines.append(f"| {h} | | | {cost:.1f} |" + " |" * (len(QUANTITIES) - 1))
    lines.append("\nMean ± 95% interval over the training seeds (Student's t) of each seed's "
                 "meta-test (its mean over the held-out tasks); a point of one seed: its "
                 "interval over the tasks. gain: the last k less k = 0, paired task by task "
                 "within a seed.")  # fmt: skip
    return "\n".join(lines)


def figure(curves: dict, heuristics: dict[str, float], out: Path, x_label: str,
           log_x: bool = True) -> Path:  # fmt: skip
    """Two panels against the budget: the cost at ``k = 0`` (solid) and the last ``k``
    (dashed) per label with the heuristics as horizontal lines, and the adaptation gain."""
    fig, (cost_ax, gain_ax) = plt.subplots(1, 2, figsize=(11, 4))
    ticks = sorted({b for budgets in curves.values() for b in budgets})
    for i, (label, budgets) in enumerate(curves.items()):
        shift = 1 + 0.025 * (i - (len(curves) - 1) / 2)  # the labels side by side at a budget
        xs = [b * shift if log_x else b + shift - 1 for b in budgets]
        for name, style in (("k = 0", "-"), ("last k", "--")):
            ys = [p[name]["mean"] for p in budgets.values()]
            err = [p[name]["ci95"] for p in budgets.values()]
            cost_ax.errorbar(xs, ys, yerr=err, fmt=style + "o", color=f"C{i}", capsize=3,
                             label=f"{label}, {name}")  # fmt: skip
        gain_ax.errorbar(xs, [p["gain"]["mean"] for p in budgets.values()],
                         yerr=[p["gain"]["ci95"] for p in budgets.values()], fmt="-o",
                         color=f"C{i}", capsize=3, label=label)  # fmt: skip
    for j, (h, cost) in enumerate(heuristics.items()):
        if h in ("greedy_tuned", "greedy_gain", "planner"):
            cost_ax.axhline(cost, ls=":", color=f"C{len(curves) + j}", label=h)
    gain_ax.axhline(0.0, color="black", lw=0.8)
    for ax, y in ((cost_ax, "cost on the held-out tasks"),
                  (gain_ax, "adaptation gain (last k - k = 0)")):  # fmt: skip
        ax.set_xlabel(x_label)
        ax.set_ylabel(y)
        if log_x:
            ax.set_xscale("log")
        ax.set_xticks(ticks, [f"{b:g}" for b in ticks])
        ax.minorticks_off()
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def parse_points(items: list[str]) -> dict[str, dict[float, list[Path]]]:
    """``["LABEL@BUDGET=PATH", ...]`` -> ``{label: {budget: [path, ...]}}``; a malformed item or
    a missing file is a ``ValueError`` naming it."""
    points: dict[str, dict[float, list[Path]]] = {}
    for item in items:
        head, sep, path = item.partition("=")
        label, at, budget = head.rpartition("@")
        try:
            value = float(budget)
        except ValueError:
            value = None
        if not sep or not at or not label or value is None:
            raise ValueError(f"--point {item!r}: expected LABEL@BUDGET=META_TEST_JSON "
                             "(e.g. mlcadrl@300=run/meta_test.json)")  # fmt: skip
        if not Path(path).is_file():
            raise ValueError(f"--point {item!r}: {path} is not a file")
        points.setdefault(label, {}).setdefault(value, []).append(Path(path))
    return points
