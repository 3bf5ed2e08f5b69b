"""Issue 22's new-user frictions, each as the user meets it on the command line: a run dir that
holds a run is never replaced silently, a failed start leaves no folder, a resume with another
agent names the choices, Hydra's own errors are one line with exit status 2, a checkpoint holds
only what resuming needs, and ``--help`` lists every config group."""

import json
import os
import re
import subprocess
import sys

import pytest
import torch
from hydra import compose, initialize_config_dir

from tests.conftest import CONF_DIR
from uav_torchrl.errors import EXIT_BAD_INPUT
from uav_torchrl.training.checkpoint import CheckpointError
from uav_torchrl.training.experiment import Experiment
from uav_torchrl.training.logging import read_rows
from uav_torchrl.training.resume import resumed_config

# default networks (their sizes are another engineer's to change), a tiny task and budget
SMALL = ["trainer=smoke", "trainer.total_frames=1000", "env.n_sensors=5", "logger=none",
         "compare_baselines=false"]  # fmt: skip
HINT = "(set HYDRA_FULL_ERROR=1 for the traceback)"


def cli(cwd, module, *args):
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    return subprocess.run([sys.executable, "-m", f"uav_torchrl.{module}", *args], cwd=cwd,
                          capture_output=True, text=True, env=env, timeout=300)  # fmt: skip


def one_line_error(out) -> str:
    """The error line of a bad-input exit (the line after it is the traceback hint)."""
    assert out.returncode == EXIT_BAD_INPUT, (out.returncode, out.stderr[-3000:])
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 2 and lines[1] == HINT, out.stderr[-3000:]
    assert lines[0].startswith("error: "), lines[0]
    return lines[0]


def composed(*overrides):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=list(overrides))


# -- 1. a run dir that holds a run ------------------------------------------------------------
def test_a_run_dir_that_holds_a_run_is_refused_unless_existing_says_overwrite(tmp_path):
    run_dir = tmp_path / "outputs" / "train" / "x"
    first = cli(tmp_path, "train", *SMALL, "logger=csv", "hydra.run.dir=outputs/train/x")
    assert first.returncode == 0, first.stderr[-3000:]
    before = {p: p.read_bytes() for p in run_dir.rglob("*") if p.is_file()}

    again = cli(tmp_path, "train", *SMALL, "seed=1", "hydra.run.dir=outputs/train/x")
    assert one_line_error(again) == (
        "error: outputs/train/x holds a run (1000 frames); pass existing=continue to resume it "
        "or existing=overwrite to replace it"
    )
    after = {p: p.read_bytes() for p in run_dir.rglob("*") if p.is_file()}
    assert after == before  # not a byte changed, its .hydra/ included

    over = cli(tmp_path, "train", *SMALL, "seed=1", "existing=overwrite",
               "hydra.run.dir=outputs/train/x")  # fmt: skip
    assert over.returncode == 0, over.stderr[-3000:]
    assert [r["frames"] for r in read_rows(run_dir / "metrics.csv", 10**9)] == [1000]
    assert (run_dir / "train.log").read_text().count("run dir:") == 1  # not appended to
    assert not (run_dir / "csv").exists()  # the old run's logger files went with it
    assert "seed: 1" in (run_dir / ".hydra" / "config.yaml").read_text()
    assert torch.load(run_dir / "checkpoints" / "last.pt", weights_only=True)["config"]["seed"] == 1


def test_existing_names_its_values_when_unknown(tmp_path):
    line = one_line_error(cli(tmp_path, "train", *SMALL, "existing=fresh"))
    assert "existing='fresh' is unknown: allowed one of ['refuse', 'continue', 'overwrite']" in line
    assert not (tmp_path / "outputs").exists()


# -- 2. a failed start leaves no folder -------------------------------------------------------
def test_a_resume_of_a_dir_that_does_not_exist_leaves_no_folder(tmp_path):
    one_line_error(cli(tmp_path, "train", *SMALL, "resume=outputs/train/does_not_exist"))
    assert not (tmp_path / "outputs").exists(), list((tmp_path / "outputs").rglob("*"))


def test_a_failed_start_keeps_a_dir_that_was_there_before(tmp_path):
    mine = tmp_path / "outputs" / "train" / "mine"
    mine.mkdir(parents=True)
    (mine / "notes.txt").write_text("mine\n")
    one_line_error(cli(tmp_path, "train", *SMALL, f"resume={mine}"))
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt", "train.log"]


# -- 3. resuming with another agent -----------------------------------------------------------
def test_resuming_with_another_agent_names_the_choice_first_on_one_short_line(tmp_path):
    run_dir = tmp_path / "run"
    assert cli(tmp_path, "train", *SMALL, f"hydra.run.dir={run_dir}").returncode == 0
    line = one_line_error(cli(tmp_path, "train", f"resume={run_dir}", "agent=dqn"))
    assert line.startswith(
        f"error: cannot resume {run_dir} with other values: this run was trained with "
        "agent=cadrl; you passed agent=dqn"
    ), line
    assert "object at 0x" not in line
    assert len(re.findall(r"\(the run was trained with", line)) <= 5, line
    # budget=<name> is trainer=<name>: refused as that, named by the run's trainer choice
    line = one_line_error(cli(tmp_path, "train", f"resume={run_dir}", "budget=reduced"))
    assert line.startswith(
        f"error: cannot resume {run_dir} with other values: this run was trained with "
        "trainer=smoke; you passed budget=reduced; "
    ), line
    assert "trainer.num_envs=40 (the run was trained with 10)" in line
    # a checkpoint written before the choices were saved still resumes, and says no less
    ckpt = run_dir / "checkpoints" / "last.pt"
    saved = torch.load(ckpt, weights_only=True)
    assert saved["choices"]["agent"] == "cadrl"
    del saved["choices"]
    torch.save(saved, ckpt)
    overrides = [f"resume={run_dir}", "agent=dqn"]
    with pytest.raises(CheckpointError) as err:
        resumed_config(composed(*overrides), overrides, ["agent", "env", "trainer", "logger"])
    message = str(err.value)
    assert "object at 0x" not in message and "(absent)" in message
    assert len(re.findall(r"\(the run was trained with", message)) <= 5, message
    overrides = [f"resume={run_dir}", "trainer.total_frames=2000"]
    cfg, _ = resumed_config(composed(*overrides), overrides, ["agent", "env", "trainer"])
    Experiment(cfg, tmp_path / "unused", name="cadrl").run()
    assert json.loads((run_dir / "eval.json").read_text())["frames"] == 2000


# -- 4. Hydra's own errors --------------------------------------------------------------------
@pytest.mark.parametrize(
    ("module", "args", "expected"),
    [
        ("train", ["trainer.total_frame=4000"],
         "error: trainer.total_frame is not a config key: did you mean trainer.total_frames?"),
        ("train", ["traner.total_frames=4000"],
         "error: traner is not a config key: did you mean trainer?"),
        ("train", ["agent=sac"],
         "error: agent=sac is not an option of agent: allowed cadrl, "),
        ("train", ["agent/loss=trpx"],
         "error: agent/loss=trpx is not an option of agent/loss: allowed a2c, ddpg, dqn, kl_ppo, "
         "pdqn, ppo, reinforce, trpo, "),
        ("train", ["seed=abc"], "error: seed='abc' is not an int: allowed an int in [0, inf)"),
        ("train", ["trainer.total_frames=[1"], "error: cannot parse the override "
                                               "'trainer.total_frames=[1': "),
        ("evaluate", ["eval.episode=3"],
         "error: eval.episode is not a config key: did you mean eval.episodes?"),
        ("evaluate", ["policy=greedx"], "error: policy=greedx is not an option of policy: "),
        ("meta_test", ["meta_test.step=3"],
         "error: meta_test.step is not a config key: did you mean meta_test.steps?"),
    ],
)  # fmt: skip
def test_hydra_errors_are_one_line_with_exit_status_2(tmp_path, module, args, expected):
    line = one_line_error(cli(tmp_path, module, *args))
    assert line.startswith(expected), line
    assert not (tmp_path / "outputs").exists()


@pytest.mark.skipif(torch.cuda.is_available(), reason="CUDA is available")
def test_an_unavailable_device_is_named_and_leaves_no_folder(tmp_path):
    for module in ("train", "evaluate"):
        line = one_line_error(cli(tmp_path, module, "device=cuda"))
        assert line == "error: device='cuda' is not available: allowed cpu", line
    line = one_line_error(cli(tmp_path, "train", "device=gpu"))
    assert line.startswith("error: device='gpu' is not a device: allowed cpu"), line
    assert not (tmp_path / "outputs").exists()


# -- 5. a checkpoint holds what resuming needs ------------------------------------------------
def test_an_off_policy_checkpoint_holds_only_the_filled_part_of_its_buffer(tmp_path):
    cfg = composed("agent=dqn", *SMALL, "trainer.total_frames=2000", "agent.q_cells=[64]")
    experiment = Experiment(cfg, tmp_path / "run", name="dqn")
    experiment.run()
    ckpt = tmp_path / "run" / "checkpoints" / "last.pt"
    filled = experiment.agent.buffer[: len(experiment.agent.buffer)]
    assert len(experiment.agent.buffer) == 2000 < cfg.agent.replay.buffer_size == 100_000
    row_bytes = sum(v[0].numel() * v.element_size() for v in filled.values(True, True))
    params = sum(p.numel() * p.element_size() for p in experiment.agent.parameters())
    # 2000 transitions, the networks and their Adam moments, and 1 MB for the rest (RNG
    # states, the config, the env's in-flight episodes); the whole 100k-row storage would be
    # 50x the transitions
    bound = 2000 * row_bytes + 4 * params + 2**20
    assert ckpt.stat().st_size < bound, (ckpt.stat().st_size, bound)
    assert ckpt.stat().st_size < 100_000 * row_bytes / 10


# -- 6. --help lists every group --------------------------------------------------------------
def groups_under(folder):
    return sorted(str(p.parent.relative_to(CONF_DIR)) for p in folder.rglob("*.yaml")
                  if p.parent != CONF_DIR)  # fmt: skip


@pytest.mark.parametrize(
    ("module", "own", "other"),
    [("train", ["agent", "env", "trainer", "budget", "agent_budget", "logger", "experiment"],
      "policy"),
     ("evaluate", ["env", "policy"], "trainer")],
)  # fmt: skip
def test_help_lists_every_config_group_with_the_launchers_and_sweepers_hydra_can_load(
    tmp_path, module, own, other
):
    out = cli(tmp_path, module, "--help")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    expected = set()
    for group in own:
        expected |= set(groups_under(CONF_DIR / group))
    assert {"agent/replay", "agent/warm_start", "agent/target"} <= expected or module != "train"
    listed = {line.split(":")[0] for line in lines if re.match(r"^[a-z_/]+:", line)}
    for group in expected | {"hydra/launcher", "hydra/sweeper"}:
        assert group in listed, group
    assert other not in listed and "hydra/job_logging" not in listed
    for group, names in [("hydra/launcher", ["basic", "joblib", "submitit_local",
                                             "submitit_slurm", "slurm"]),
                         ("hydra/sweeper", ["basic", "optuna"])]:  # fmt: skip
        start = lines.index(f"{group}:") + 1
        block = lines[start : start + len(names) + 3]
        for name in names:
            assert any(line.split()[0] == name for line in block if line.strip()), (name, block)
    assert len(lines) < 175, len(lines)  # a screenful per group table, not a dump
    assert "n_sensors=20" in out.stdout  # every value still shown, as key=value


# -- after review: what a failed start or an overwrite must never delete ---------------------
def test_a_failed_start_keeps_empty_dirs_and_parents_that_were_there_and_the_working_dir(tmp_path):
    (tmp_path / "pre_empty").mkdir()
    (tmp_path / "usr" / "keep").mkdir(parents=True)
    (tmp_path / "here").mkdir()
    one_line_error(cli(tmp_path, "train", *SMALL, "seed=-1", "hydra.run.dir=pre_empty"))
    one_line_error(cli(tmp_path, "train", *SMALL, "seed=-1", "hydra.run.dir=usr/keep/run1"))
    one_line_error(cli(tmp_path / "here", "train", *SMALL, "seed=-1", "hydra.run.dir=."))
    assert (tmp_path / "pre_empty").is_dir() and (tmp_path / "here").is_dir()
    assert (tmp_path / "usr" / "keep").is_dir() and not (
        tmp_path / "usr" / "keep" / "run1"
    ).exists()
    one_line_error(cli(tmp_path, "train", *SMALL, "seed=-1"))  # its own outputs/train/<time>
    assert not (tmp_path / "outputs").exists()


def test_overwrite_deletes_only_the_runs_files_and_only_once_the_new_run_is_checked(tmp_path):
    run_dir = tmp_path / "x"
    assert cli(tmp_path, "train", *SMALL, "logger=csv", "hydra.run.dir=x").returncode == 0
    (run_dir / "checkpoints" / "my_best_copy.pt").write_text("mine")
    (run_dir / "csv" / "notes.txt").write_text("mine")
    typo = cli(tmp_path, "train", *SMALL, "existing=overwrite", "agent.loss.max_kl=-1",
               "hydra.run.dir=x")  # fmt: skip
    assert "agent.loss.max_kl=-1" in one_line_error(typo)
    assert (run_dir / "checkpoints" / "last.pt").is_file()  # the earlier run is still there
    assert (run_dir / "metrics.csv").is_file()
    over = cli(tmp_path, "train", *SMALL, "existing=overwrite", "hydra.run.dir=x")
    assert over.returncode == 0, over.stderr[-3000:]
    assert (run_dir / "checkpoints" / "my_best_copy.pt").read_text() == "mine"
    assert (run_dir / "csv" / "notes.txt").read_text() == "mine"
    assert not (run_dir / "csv" / "x").exists()  # the earlier run's CSV logger folder


def test_a_run_dir_holding_an_evaluate_report_is_refused_in_one_line(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "eval.json").write_text(json.dumps({"policy": "greedy", "metrics": {}}))
    line = one_line_error(cli(tmp_path, "train", *SMALL, "hydra.run.dir=x"))
    assert "holds a run" in line and "existing=overwrite" in line


def test_importing_the_package_leaves_hydras_error_reports_alone(tmp_path):
    code = ("import uav_torchrl, uav_torchrl.cli\n"
            "from hydra._internal import utils\n"
            "assert not getattr(utils.run_and_report, 'one_line', False)\n"
            "import uav_torchrl.train\n"
            "assert utils.run_and_report.one_line\n")  # fmt: skip
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
