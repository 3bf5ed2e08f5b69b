"""What a user sees of the entry points: their own help pages, one-line errors with the exit
status of bad input and no empty run folder left behind, flat multirun job folders, and
plots that say what a run logged."""

import os
import re
import subprocess
import sys

import pytest

from tests.integration.test_train import NETS, run
from uav_torchrl.errors import EXIT_BAD_INPUT
from uav_torchrl.training.evaluation import format_table

SMALL = [*NETS, "env.n_sensors=5", "logger=none", "compare_baselines=false"]


def cli(tmp_path, module, *args):
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    return subprocess.run([sys.executable, "-m", f"uav_torchrl.{module}", *args], cwd=tmp_path,
                          capture_output=True, text=True, env=env, timeout=300)  # fmt: skip


@pytest.mark.parametrize(
    ("module", "own", "other"),
    [("train", ["agent:", "agent/loss:", "trainer:", "logger:", "env:"], "policy:"),
     ("evaluate", ["policy:", "env:"], "trainer:"),
     ("plot_episode", ["policy:", "env:"], "trainer:")],
)  # fmt: skip
def test_help_lists_the_entry_points_own_groups_with_an_example(tmp_path, module, own, other):
    out = cli(tmp_path, module, "--help")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith(f"python -m uav_torchrl.{module}: ")
    assert "Examples:" in out.stdout and "Exit status: 0 done, 2 bad input" in out.stdout
    for group in own:
        assert group in lines, group
    assert other not in lines
    listed = re.search(r"^  trpo +TRPO \(Schulman et al. 2015\)", out.stdout, re.MULTILINE)
    assert (listed is not None) == (module == "train")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["agent.loss.max_kl=-1"], "agent.loss.max_kl=-1 out of range: allowed a number in (0,"),
        (["agent.actor.trunk.cells=abc"],
         "agent.actor.trunk.cells='abc' is invalid: allowed a list of positive ints"),
        (["env.solar_prob=1.5"], "env.solar_prob=1.5 out of range: allowed [0, 1]"),
        (["trainer.num_envs=0"], "trainer.num_envs=0 out of range: allowed an int in [1, inf)"),
        (["resume=missing"], "checkpoint missing/checkpoints/last.pt does not exist"),
    ],
)  # fmt: skip
def test_bad_input_is_one_line_with_its_exit_status_and_leaves_no_run_folder(
    tmp_path, args, message
):
    out = cli(tmp_path, "train", *SMALL, *args)
    assert out.returncode == EXIT_BAD_INPUT, out.stderr
    first, second = out.stderr.strip().splitlines()
    assert first.startswith("error: ") and message in first, first
    assert second == "(set HYDRA_FULL_ERROR=1 for the traceback)"
    assert not (tmp_path / "outputs").exists()


def test_checkpoint_errors_of_evaluate_are_one_line(tmp_path):
    (tmp_path / "text.pt").write_text("not a checkpoint\n")
    out = cli(tmp_path, "evaluate", "checkpoint=text.pt")
    assert out.returncode == EXIT_BAD_INPUT
    assert out.stderr.splitlines()[0].startswith(
        "error: checkpoint text.pt is corrupt or not a torch file (UnpicklingError): give"
    )
    run(tmp_path, "trainer.total_frames=1000").run()  # trained with env.n_sensors=5
    out = cli(tmp_path, "evaluate", f"checkpoint={tmp_path / 'run'}", "env.n_sensors=7")
    assert out.returncode == EXIT_BAD_INPUT
    assert "does not fit this env: the agent was trained with env.n_sensors=5, now 7" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 2
    assert not (tmp_path / "outputs").exists()


def test_multirun_over_a_nested_group_gives_flat_job_folders_and_logs(tmp_path):
    out = cli(tmp_path, "train", "-m", *SMALL, "trainer.total_frames=1000",
              "agent/loss=ppo,trpo", "hydra.sweep.dir=sweep")  # fmt: skip
    assert out.returncode == 0, out.stderr
    jobs = sorted(p.name for p in (tmp_path / "sweep").iterdir() if p.is_dir())
    assert [job[:2] for job in jobs] == ["0_", "1_"]
    assert "agent-loss=ppo" in jobs[0] and "agent-loss=trpo" in jobs[1]
    for job in jobs:
        assert (tmp_path / "sweep" / job / "metrics.csv").exists()
        assert "results:" in (tmp_path / "sweep" / job / "train.log").read_text()


def test_plots_name_what_is_missing(tmp_path, capsys):
    from uav_torchrl.plots import main as plots

    run(tmp_path, "env=gym", "trainer.total_frames=2000",
        base=[*NETS, "logger=none"], name="gym").run()  # fmt: skip
    out = tmp_path / "gym.png"
    plots(["learning-curve", str(tmp_path / "gym"), "--out", str(out)])  # picks eval/return
    assert out.read_bytes()[:4] == b"\x89PNG"
    cases = [
        ([str(tmp_path / "gym"), "--metric", "eval/cost"], "'eval/cost' was not logged"),
        ([str(tmp_path / "gym"), "--train-metric", "x"], "available: ['train/reward'"),
        ([str(tmp_path / "nothing")], "run dir"),
        ([str(tmp_path)], "has no metrics.csv"),
    ]
    for args, message in cases:
        with pytest.raises(SystemExit) as exit_:
            plots(["learning-curve", *args, "--out", str(out)])
        assert exit_.value.code == 2
        assert message in capsys.readouterr().err, args


def test_the_table_says_what_plus_minus_means():
    stats = {"cost": {"mean": 1.0, "std": 0.5, "n": 20}}
    table = format_table({"a": stats, "b": stats})
    assert table.splitlines()[-1] == (
        "mean ± standard deviation over the episodes of each row (n = 20)"
    )
