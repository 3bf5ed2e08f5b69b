"""The task-change study (Fig. 7) as a Hydra study end to end at a tiny scale: each job trains
its method on both tasks, a study launched again keeps its finished jobs, and the report writes
the curves, table and figure; and what the studies' helpers share."""

import json
import os
import signal
import subprocess
import sys

import pytest
from omegaconf import OmegaConf

from uav_torchrl.errors import ConfigError
from uav_torchrl.experiments import common, task_change
from uav_torchrl.experiments.common import mean_ci
from uav_torchrl.report import main as report
from uav_torchrl.training.checkpoint import rng_state, save_checkpoint

TINY = ["agent.actor.trunk.cells=[16]", "agent.actor.scorer_cells=[8]", "agent.critic.cells=[16]",
        "trainer.compile_policy=false"]  # fmt: skip
# every run of a job gets the tiny networks (task_change.overrides: a list of overrides)
TINY_RUNS = "task_change.overrides=[" + ",".join(f"'{o}'" for o in TINY) + "]"


def study(tmp_path, *args):
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    command = [sys.executable, "-m", "uav_torchrl.train", "-m", "experiment=fig7_task_change",
               "budget=smoke", "hydra/launcher=basic", TINY_RUNS, *args]  # fmt: skip
    return subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, env=env,
                          timeout=900)  # fmt: skip


def refused(tmp_path, *overrides):
    """A single run of the study with ``overrides``, which must exit with status 2; its stderr."""
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    done = subprocess.run([sys.executable, "-m", "uav_torchrl.train", "experiment=fig7_task_change",
                           *overrides, f"hydra.run.dir={tmp_path / 'run'}"],
                          capture_output=True, text=True, env=env, timeout=300)  # fmt: skip
    assert done.returncode == 2, done.stderr[-2000:]
    return done.stderr


def check_curves(result: dict, episodes: int) -> None:
    assert len(result["curves"]) == 2
    for points in result["curves"]:
        xs = [e for e, _ in points]
        assert xs[0] == 0 and xs[-1] == episodes, (result["method"], xs)


def test_the_task_change_study_runs_its_jobs_keeps_them_and_reports(tmp_path, capsys):
    done = study(tmp_path, "seed=0", "task_change.method=cadrl,tlcadrl")
    assert done.returncode == 0, done.stderr[-3000:]
    sweep = tmp_path / "outputs" / "experiments" / "fig7_task_change" / "smoke"
    jobs = task_change.jobs(sweep)
    results = [json.loads((j / "task_change.json").read_text()) for j in jobs]
    assert sorted(r["method"] for r in results) == ["cadrl", "tlcadrl"]
    for r in results:
        check_curves(r, 30)
        greedy, random = r["heuristics"]["greedy"], r["heuristics"]["random"]
        assert len(greedy) == 2 and all(g < x for g, x in zip(greedy, random, strict=True))
        assert len(r["heuristics"]["planner"]) == 2  # the planning reference on both tasks
    tl = next(j for j in jobs if "tlcadrl" in j.name)
    assert (tl / "pretrain" / "tlcadrl" / "eval.json").is_file()  # its source task
    stamp = (tl / "task_change.json").stat().st_mtime
    again = study(tmp_path, "seed=0", "task_change.method=cadrl,tlcadrl")
    assert again.returncode == 0, again.stderr[-3000:]
    assert (tl / "task_change.json").stat().st_mtime == stamp  # a finished job is kept
    report([str(sweep)])
    table = (sweep / "report" / "task_change.md").read_text()
    assert "| cadrl |" in table and "| tlcadrl |" in table and "30 episodes" in table
    assert "| AoI heuristic at its best speed |" in table
    assert "| planner (lookahead over the gain heuristic) |" in table
    assert (sweep / "report" / "fig7_task_change.png").read_bytes()[:4] == b"\x89PNG"
    report([str(sweep)])  # again: the report's own task_change.json is not read as a job
    assert (sweep / "report" / "task_change.md").read_text() == table


@pytest.mark.slow  # about 4 minutes: every method's pretraining and both phases
def test_every_method_of_the_task_change_study(tmp_path):
    done = study(tmp_path, "seed=0")
    assert done.returncode == 0, done.stderr[-3000:]
    sweep = tmp_path / "outputs" / "experiments" / "fig7_task_change" / "smoke"
    results = {r["method"]: r for r in (json.loads((j / "task_change.json").read_text())
                                        for j in task_change.jobs(sweep))}  # fmt: skip
    assert set(results) == set(task_change.METHODS)
    for r in results.values():
        check_curves(r, 30)
    assert [e for e, _ in results["mlcadrl"]["curves"][0]][:3] == [0, 5, 10]  # 2 steps of K = 5


def test_a_bad_task_change_option_is_one_line_and_exit_status_2(tmp_path):
    stderr = refused(tmp_path, "task_change.method=sac")
    err = stderr.strip().splitlines()
    assert "task_change.method='sac'" in err[0] and "Traceback" not in stderr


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


def test_a_bad_override_of_the_studys_runs_is_one_line_naming_it(tmp_path):
    stderr = refused(tmp_path, "task_change.overrides=['agent.nope=1']", "budget=smoke")
    first = stderr.strip().splitlines()[0]
    assert "a run of the study: agent.nope is not a config key" in first, first


def test_a_corrupt_job_result_is_named_by_the_report(tmp_path, capsys):
    job = tmp_path / "0_seed=0,task_change.method=cadrl"
    job.mkdir()
    (job / "task_change.json").write_text('{"method": "cad')
    with pytest.raises(SystemExit):
        report([str(tmp_path)])
    err = capsys.readouterr().err
    assert f"{job / 'task_change.json'} is not a task-change result" in err


def test_a_pretrained_checkpoint_replaces_the_methods_pretraining(tmp_path, monkeypatch):
    def no_training(*args):
        raise AssertionError("a pretrained method trained its own start")

    monkeypatch.setattr(task_change, "train", no_training)
    job = tmp_path / "0_agent=cadrl_dr,seed=2" / "checkpoints"  # another study's job dir
    job.mkdir(parents=True)
    payload = {"iteration": 7500, "frames": 15_000_000, "agent": {}, "rng": rng_state(),
               "config": {}}  # fmt: skip
    save_checkpoint(job / "iteration_007500.pt", payload)
    pretrained = {"cadrl_dr": str(tmp_path / "*_agent=cadrl_dr,seed={seed}/checkpoints/*.pt")}
    source, budget = task_change.pretrain("cadrl_dr", 2, tmp_path / "pretrain", 30, 60000, [],
                                          pretrained)  # fmt: skip
    assert source == job / "iteration_007500.pt" and budget == "15M frames across tasks"
    assert not (tmp_path / "pretrain").exists()  # nothing trained
    assert task_change.pretrain("cadrl", 2, tmp_path / "pretrain", 30, 60000, [],
                                pretrained) == (None, "none")  # fmt: skip
    run_dir = {"cadrl_dr": str(tmp_path / "*_agent=cadrl_dr,seed={seed}")}  # a run's dir
    (job / "last.pt").write_bytes((job / "iteration_007500.pt").read_bytes())
    assert task_change.pretrain("cadrl_dr", 2, tmp_path, 30, 60000, [], run_dir)[0] == (
        job / "last.pt"
    )


@pytest.mark.slow  # about a minute: a TL source, then a job that fine-tunes from it
def test_a_job_starts_from_a_pretrained_checkpoint_instead_of_its_own_pretraining(tmp_path):
    # the TL source trained elsewhere (another study's job dir: "=" and "," in its name)
    source = common.train(["trainer=smoke", "logger=none", "seed=0", *TINY],
                          tmp_path / "other" / "0_agent=cadrl,seed=0", "cadrl")  # fmt: skip
    pattern = "other/*_agent=cadrl,seed={seed}/checkpoints/last.pt"  # relative to the launch dir
    done = study(tmp_path, "seed=0", "task_change.method=tlcadrl", "compare_planner=false",
                 f"task_change.pretrained.tlcadrl='{pattern}'")  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    (job,) = task_change.jobs(tmp_path / "outputs" / "experiments" / "fig7_task_change" / "smoke")
    result = json.loads((job / "task_change.json").read_text())
    check_curves(result, 30)
    frames = json.loads((source / "eval.json").read_text())["frames"]
    assert result["budget"] == f"{frames / 1e6:g}M frames on the 20-SN task"
    assert result["pretrained"] == str(source / "checkpoints" / "last.pt")
    assert not (job / "pretrain").exists()  # nothing pretrained in the job itself


def test_a_pretrained_checkpoint_that_matches_none_or_a_wrong_method_names_the_field(tmp_path):
    with pytest.raises(ConfigError, match=r"task_change\.pretrained\.mlcadrl=.*"
                       r"matches 0 files for seed 3"):  # fmt: skip
        task_change.pretrained_checkpoint("mlcadrl", str(tmp_path / "s{seed}" / "*.pt"), 3)
    for i in (1, 2):
        (tmp_path / f"{i}_seed=3").mkdir()
        (tmp_path / f"{i}_seed=3" / "last.pt").write_bytes(b"")
    with pytest.raises(ConfigError, match="matches 2 files for seed 3"):
        task_change.pretrained_checkpoint("mlcadrl", str(tmp_path / "*_seed={seed}/last.pt"), 3)
    found = task_change.pretrained_checkpoint("mlcadrl", str(tmp_path / "1_seed={seed}/*.pt"), 3)
    assert found == tmp_path / "1_seed=3" / "last.pt"
    stderr = refused(tmp_path, "task_change.pretrained.cadrl=x.pt", "budget=smoke")
    first = stderr.strip().splitlines()[0]
    assert "task_change.pretrained.cadrl is not a config key" in first, first  # from scratch
    options = {"method": "cadrl", "adapt_steps": 2, "episodes": 30, "meta_iterations": 2,
               "source_frames": 4000, "tasks": [[], []],
               "pretrained": {"cadrl": "x.pt"}}  # fmt: skip
    with pytest.raises(ConfigError, match=r"task_change\.pretrained='cadrl'"):  # the API's check
        task_change.options(OmegaConf.create({"task_change": options}))
