"""The meta-test's statistics: per-task means, intervals over the tasks, changes paired task
by task, and the comparison table of several meta-tests."""

from pathlib import Path

import pytest
import torch

from uav_torchrl.envs import TaskSampler, UAVEnvConfig
from uav_torchrl.meta import summary as S
from uav_torchrl.training.evaluation import mean_ci

# 3 tasks x 2 episodes; two adaptation repeats
K0 = [10.0, 12.0, 20.0, 22.0, 30.0, 34.0]
K1 = [[9.0, 11.0, 19.0, 19.0, 29.0, 31.0], [8.0, 10.0, 20.0, 20.0, 28.0, 30.0]]
TUNED = torch.tensor([11.0, 11.0, 21.0, 21.0, 31.0, 31.0])


def report(method="m", seed=0, tasks="abc"):
    start = S.task_means(K0, 3)
    reference = S.task_means(TUNED.tolist(), 3)
    steps = [S.step_entry(0, 0, [K0, K0], 3, start, reference),
             S.step_entry(1, 500, K1, 3, start, reference)]  # fmt: skip
    heuristics = {name: S.heuristic_entry(TUNED + i, 3) for i, name in enumerate(S.HEURISTICS)}
    heuristics[S.REFERENCE]["speed"] = 10.0
    protocol = {"seed": seed, "episodes": 2, "deterministic": True, "tasks": tasks, "count": 3,
                "adapt_seeds": 2}  # fmt: skip
    return {"method": method, "tasks": 3, "protocol": protocol, "steps": steps,
            "heuristics": heuristics}  # fmt: skip


def test_intervals_are_over_the_task_means_and_changes_are_paired_by_task():
    start = S.task_means(K0, 3)
    assert start == [11.0, 21.0, 32.0]
    entry = S.step_entry(1, 500, K1, 3, start, S.task_means(TUNED.tolist(), 3))
    assert entry["per_task"] == [9.5, 19.5, 29.5]  # each task: its episodes and both repeats
    assert entry["over_tasks"]["n"] == 3 and entry["cost"]["n"] == 12  # 3 tasks; 12 episodes
    mean, half = mean_ci([9.5, 19.5, 29.5])
    assert entry["over_tasks"] == {"mean": mean, "ci95": half, "n": 3}
    # the paired change: -1.5, -1.5, -2.5 (t_{0.975,2} = 4.303 on their sd)
    assert entry["change"]["mean"] == pytest.approx(-11 / 6)
    assert entry["change"]["ci95"] == pytest.approx(4.303 * (1 / 3) ** 0.5 / 3**0.5)
    assert entry["vs_greedy_tuned"]["mean"] == pytest.approx(-1.5)
    assert entry["vs_greedy_tuned"]["ci95"] == 0.0  # -1.5 for every task
    assert entry["repeats"] == pytest.approx([(10 + 19 + 30) / 3, (9 + 20 + 29) / 3])


def test_the_table_puts_methods_beside_the_heuristics_on_the_same_tasks():
    text = S.table({"mlcadrl": report("mlcadrl"), "cadrl": report("cadrl")})
    lines = text.splitlines()
    assert lines[0].startswith("| method | k = 0 | k = 1 | change at last k |")
    assert lines[2].startswith("| mlcadrl | 21.3 ± ") and lines[3].startswith("| cadrl |")
    assert "| -1.8 ± " in lines[2]  # the change at k = 1
    assert lines[4].startswith("| greedy_tuned (10 m/s) | 21.0 ± 24.8 |")  # ±: over the tasks
    assert [line.split(" |")[0] for line in lines[5:9]] == ["| greedy_gain", "| planner",
                                                            "| greedy", "| random"]  # fmt: skip
    assert "over the 3 held-out tasks" in text


@pytest.mark.parametrize(("other", "field"), [(report(seed=1), "seed"),
                                              (report(tasks="xyz"), "tasks")])  # fmt: skip
def test_meta_tests_of_other_tasks_or_episodes_do_not_compare(other, field):
    with pytest.raises(ValueError, match=rf"meta_test.compare='b' does not fit: .*\({field}:"):
        S.table({"a": report(), "b": other})
    old = {k: v for k, v in report().items() if k != "protocol"}
    with pytest.raises(ValueError, match=r"meta_test.compare='b' is of an older format"):
        S.table({"a": report(), "b": old})


def test_labels_and_the_task_fingerprint():
    paths = [Path("x/meta_test.json"), Path("y/meta_test.json"), Path("z/meta_test.json")]
    reports = [{"method": m, "protocol": {"alpha": 0.1}} for m in ("mlcadrl", "mlcadrl", "cadrl")]
    assert S.labels(paths, reports) == ["mlcadrl (alpha 0.1), x", "mlcadrl (alpha 0.1), y",
                                        "cadrl (alpha 0.1)"]  # fmt: skip
    cfg = UAVEnvConfig(n_sensors=3, max_sensors=4)
    tasks = TaskSampler(cfg, 2, 4, seed=1000).sample(2)
    assert S.task_hash(tasks) == S.task_hash(TaskSampler(cfg, 2, 4, seed=1000).sample(2))
    assert S.task_hash(tasks) != S.task_hash(TaskSampler(cfg, 2, 4, seed=1001).sample(2))
