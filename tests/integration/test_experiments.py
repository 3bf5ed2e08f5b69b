"""The experiment scripts end to end at a tiny scale: the task-change study (Fig. 7) trains
every method on both tasks, reuses finished runs, and writes its curves, table and figure."""

import json
import signal

import pytest

from uav_torchrl.experiments import common, task_change
from uav_torchrl.experiments.common import mean_ci

TINY = ["agent.actor.trunk.cells=[16]", "agent.actor.scorer_cells=[8]", "agent.critic.cells=[16]",
        "trainer.compile_policy=false"]  # fmt: skip


@pytest.mark.slow  # about 3 minutes: 11 training runs
def test_task_change_runs_every_method_on_both_tasks_and_writes_its_report(tmp_path, capsys):
    out, fig = tmp_path / "study", tmp_path / "fig.png"
    args = ["--seeds", "0", "--out", str(out), "--episodes", "30", "--meta-iterations", "1",
            "--source-frames", "2000", "--figure", str(fig), *TINY]  # fmt: skip
    task_change.main(args)
    summary = json.loads((out / "task_change.json").read_text())
    curves = summary["curves"]["0"]
    assert set(curves) == set(task_change.METHODS)
    for method, phases in curves.items():
        assert len(phases) == 2
        for points in phases:
            episodes = [e for e, _ in points]
            assert episodes[0] == 0 and episodes[-1] == 30, (method, episodes)
    assert [e for e, _ in curves["mlcadrl"][0]][:3] == [0, 5, 10]  # two inner steps of K = 5
    table = (out / "task_change.md").read_text()
    assert "| mlcadrl |" in table and "30 episodes" in table
    assert "| AoI heuristic (paper: full speed) |" in table
    assert "| AoI heuristic at its best speed |" in table
    greedy, random = summary["heuristics"]["0"]["greedy"], summary["heuristics"]["0"]["random"]
    assert len(greedy) == 2 and all(g < r for g, r in zip(greedy, random, strict=True))
    assert fig.read_bytes()[:4] == b"\x89PNG"
    stamp = (out / "seed0" / "phase1" / "cadrl" / "eval.json").stat().st_mtime
    task_change.main(args)  # finished runs are reused
    assert (out / "seed0" / "phase1" / "cadrl" / "eval.json").stat().st_mtime == stamp
    other = [a if a != "1" else "2" for a in args]  # another meta-training budget, same --out
    capsys.readouterr()
    with pytest.raises(SystemExit) as error:
        task_change.main(other)
    assert error.value.code == 2
    assert "error:" in capsys.readouterr().err  # one line naming the run dir and the overrides


def test_mean_and_95_percent_interval():
    mean, half = mean_ci([1.0, 2.0, 3.0])
    assert mean == 2.0 and abs(half - 4.303 * 1.0 / 3**0.5) < 1e-3
    assert mean_ci([5.0]) == (5.0, 0.0)


def test_a_stop_signal_stops_the_study_with_the_signal_exit_status(tmp_path, monkeypatch, capsys):
    def stopped(self):  # what Experiment.run does after SIGTERM: checkpoint, return None
        self.stopped_by = signal.SIGTERM
        return None

    monkeypatch.setattr(common.Experiment, "run", stopped)
    with pytest.raises(SystemExit) as stop:
        common.train(["trainer=smoke", "logger=none"], tmp_path / "run", "cadrl")
    assert stop.value.code == 143
    assert "SIGTERM stopped" in capsys.readouterr().err


def test_a_run_dir_made_with_other_overrides_is_not_reused(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "overrides.json").write_text(json.dumps(["trainer=smoke", "seed=0"]))
    (run / "eval.json").write_text("{}")
    with pytest.raises(ValueError, match=r"only there \['seed=0'\], only now \['seed=1'\]"):
        common.train(["trainer=smoke", "seed=1"], run, "cadrl")
    assert common.train(["trainer=smoke", "seed=0"], run, "cadrl") == run  # same: reused


def test_a_bad_override_is_one_line_and_exit_status_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as error:
        task_change.main(["--out", str(tmp_path), "--seeds", "0", "--", "agent.gamma=2.0"])
    assert error.value.code == 2
    err = capsys.readouterr().err
    assert "gamma" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
