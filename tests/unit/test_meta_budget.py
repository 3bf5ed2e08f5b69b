"""The meta-test against the meta-training budget (``python -m uav_torchrl.plots meta-budget``):
each point's costs over its training seeds, its one-seed fallback over the tasks, the
heuristics from the reports, the figure and table, and bad points named."""

import copy
import json

import pytest

from tests.unit.test_meta_summary import report
from uav_torchrl import plots
from uav_torchrl.meta import budget
from uav_torchrl.training.evaluation import mean_ci


def shifted(delta: float) -> dict:
    """A report whose every cost is ``delta`` higher (another training seed)."""
    r = copy.deepcopy(report("mlcadrl"))
    for step in r["steps"]:
        step["over_tasks"]["mean"] += delta
    return r


def write(tmp_path, name, content):
    path = tmp_path / name / "meta_test.json"
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps(content))
    return path


def test_a_point_is_the_mean_over_its_seeds_and_one_seed_falls_back_to_the_tasks(tmp_path):
    seeds = [write(tmp_path, f"s{i}", shifted(d)) for i, d in enumerate((0.0, 2.0, 4.0))]
    one = write(tmp_path, "one", report("cadrl"))
    points = budget.parse_points([f"mlcadrl@100={p}" for p in seeds] + [f"cadrl@100={one}"])
    curves, heuristics = budget.gather(points)
    at = curves["mlcadrl"][100.0]
    base = report("mlcadrl")["steps"]
    mean, half = mean_ci([base[0]["over_tasks"]["mean"] + d for d in (0.0, 2.0, 4.0)])
    assert at["k = 0"] == {"mean": mean, "ci95": half, "n": 3, "over": "seeds"}
    assert at["last k"]["mean"] == pytest.approx(base[-1]["over_tasks"]["mean"] + 2.0)
    single = curves["cadrl"][100.0]["k = 0"]
    assert single["over"] == "tasks" and single["ci95"] == base[0]["over_tasks"]["ci95"]
    assert heuristics["greedy_tuned"] == 21.0  # the reports' tuned heuristic, over the tasks
    text = budget.table(curves, heuristics)
    assert "| mlcadrl | 100 | 3 |" in text and "| cadrl | 100 | 1 (over tasks) |" in text


def test_the_command_writes_the_figure_and_its_table(tmp_path, capsys):
    a = write(tmp_path, "a", report("mlcadrl"))
    b = write(tmp_path, "b", shifted(-5.0))
    out = tmp_path / "fig" / "meta_budget.png"
    plots.main(["meta-budget", "--point", f"mlcadrl@100={a}", "--point", f"mlcadrl@300={b}",
                "--out", str(out)])  # fmt: skip
    assert out.is_file() and out.stat().st_size > 0
    lines = out.with_suffix(".md").read_text().splitlines()
    assert lines[2].startswith("| mlcadrl | 100 | 1 (over tasks) |")
    assert lines[3].startswith("| mlcadrl | 300 | 1 (over tasks) |")


@pytest.mark.parametrize(
    ("item", "match"),
    [("mlcadrl=x.json", "expected LABEL@BUDGET=META_TEST_JSON"),
     ("mlcadrl@many=x.json", "expected LABEL@BUDGET"),
     ("mlcadrl@100=missing.json", "is not a file")],
)  # fmt: skip
def test_a_bad_point_names_itself(tmp_path, capsys, item, match):
    with pytest.raises(SystemExit):
        plots.main(["meta-budget", "--point", item, "--out", str(tmp_path / "f.png")])
    assert match in capsys.readouterr().err


def test_reports_of_other_episodes_are_refused(tmp_path, capsys):
    a = write(tmp_path, "a", report("mlcadrl"))
    b = write(tmp_path, "b", report("mlcadrl", seed=1))
    with pytest.raises(SystemExit):
        plots.main(["meta-budget", "--point", f"m@100={a}", "--point", f"m@300={b}",
                    "--out", str(tmp_path / "f.png")])  # fmt: skip
    assert "meta_test.compare" in capsys.readouterr().err
