"""What a new user meets in the files a run writes and in the commands that read them, each as
the user meets it: where TensorBoard's files are, what ``train.log`` holds, a progress bar
redirected to a file, how a report names its lines and rows, what a sweep's job folders are
called, a budget that batches cannot reach, a second checkout building the C++ slot kernel
again, and what ``evaluate checkpoint=`` prints (beside the simple policies) or says when it is
given a sweep's dir."""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from tests.conftest import CONF_DIR
from uav_torchrl.errors import EXIT_BAD_INPUT, ConfigError
from uav_torchrl.report import main as report_main
from uav_torchrl.training.experiment import Experiment

REPO = Path(__file__).resolve().parents[2]
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
# default networks, a tiny task and budget
SMALL = ["trainer=smoke", "trainer.total_frames=1000", "env.n_sensors=5", "logger=none",
         "compare_baselines=false"]  # fmt: skip
HINT = "(set HYDRA_FULL_ERROR=1 for the traceback)"


def small(*changes: str) -> list[str]:
    """:data:`SMALL` with ``changes`` (``key=value``) in place of its own values of those keys."""
    keys = {c.partition("=")[0] for c in changes}
    return [o for o in SMALL if o.partition("=")[0] not in keys] + list(changes)


REFERENCES = ("greedy", "greedy_tuned", "greedy_gain", "random", "planner")


def cli(cwd, module, *args):
    """The entry point's run with stdout and stderr redirected (to pipes: not a terminal), read
    as they were written (no newline translation: a ``\r`` stays a ``\r``)."""
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    out = subprocess.run([sys.executable, "-m", f"uav_torchrl.{module}", *args], cwd=cwd,
                         capture_output=True, env=env, timeout=600)  # fmt: skip
    out.stdout, out.stderr = out.stdout.decode(), out.stderr.decode()
    return out


def one_line_error(out) -> str:
    assert out.returncode == EXIT_BAD_INPUT, (out.returncode, out.stderr[-3000:])
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 2 and lines[1] == HINT, out.stderr[-3000:]
    return lines[0]


def table_rows(text: str) -> dict[str, float]:
    """``{row label: mean cost}`` of the results table printed by train or evaluate."""
    rows = {}
    for line in text.splitlines():
        found = re.match(r"^(\S.*?)\s{2,}(-?\d+\.\d+) ± ", line)
        if found:
            rows[found.group(1)] = float(found.group(2))
    return rows


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """A two-job multirun of the train entry point (``logger=csv``), one job after another."""
    root = tmp_path_factory.mktemp("sweep")
    out = cli(root, "train", "-m", *small("logger=csv"), "seed=0,1", "hydra/launcher=basic",
              "hydra.sweep.dir=multi")  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    return root / "multi"


# -- where the files are ------------------------------------------------------------------------
def test_the_docs_say_where_tensorboards_files_are(tmp_path):
    out = cli(tmp_path, "train", *small("logger=tensorboard"), "hydra.run.dir=x")
    assert out.returncode == 0, out.stderr[-3000:]
    (events,) = (tmp_path / "x").rglob("events.out.tfevents.*")
    assert events.parent == tmp_path / "x" / "tensorboard" / "x"  # the run's name: its dir's
    said = [m for doc in DOCS for m in re.findall(r"`(<run dir>/tensorboard[^`]*)`",
                                                  doc.read_text())]  # fmt: skip
    assert said, "no doc says where logger=tensorboard writes"
    assert set(said) == {"<run dir>/tensorboard/<run name>/"}, said


# -- the log, the console, a progress bar in a file ---------------------------------------------
@pytest.fixture(scope="module")
def logged_run(tmp_path_factory):
    """A run with its progress on, stdout and stderr redirected to files as in a batch job."""
    root = tmp_path_factory.mktemp("logged")
    out = cli(root, "train", *small("trainer.progress=true", "trainer.total_frames=3000",
                                    "trainer.eval_interval=1"), "hydra.run.dir=run")  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    return out, root / "run"


def test_a_progress_bar_redirected_to_a_file_is_plain_lines_not_carriage_returns(logged_run):
    out, _ = logged_run
    assert "\r" not in out.stderr and "\r" not in out.stdout
    progress = [line for line in out.stdout.splitlines() if "eval/cost" in line]
    assert len(progress) == 3, out.stdout  # one line per evaluation (3 iterations)
    assert "3000/3000 frames" in progress[-1], progress


def test_train_log_holds_every_line_the_console_showed(logged_run):
    out, run_dir = logged_run
    logged = [re.sub(r"^\[[^]]+\]\[[^]]+\]\[[A-Z]+\] - ", "", line)
              for line in (run_dir / "train.log").read_text().splitlines()]  # fmt: skip
    assert logged == out.stdout.splitlines()
    assert any("eval/cost" in line for line in logged)  # the training's progress, not only
    assert any(line.startswith("results:") for line in logged)  # the final table


# -- names: report lines and rows, the results table, job folders --------------------------------
def fake_run(root, name, overrides, choices, cost):
    """A finished run dir as Hydra and the train entry point leave it."""
    run = root / name
    (run / ".hydra").mkdir(parents=True)
    (run / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in overrides))
    listed = "".join(f"      {k}: {v}\n" for k, v in choices.items())
    (run / ".hydra" / "hydra.yaml").write_text(f"hydra:\n  runtime:\n    choices:\n{listed}")
    (run / "metrics.csv").write_text(f"frames,iteration,eval/cost\n1000,1,{cost}\n")
    metrics = {"cost": {"mean": cost, "std": 1.0, "n": 20}}
    (run / "eval.json").write_text(json.dumps({"policy": "cadrl", "metrics": metrics}))


def test_a_report_names_its_lines_by_what_varies_and_its_rows_by_the_agent_and_its_loss(
    tmp_path, capsys
):
    multi = tmp_path / "multi"
    jobs = [(kl, seed, loss) for kl in ("0.01", "0.02") for seed in (0, 1) for loss in ("trpo",)]
    jobs.append(("0.01", 0, "ppo"))
    for i, (kl, seed, loss) in enumerate(jobs):
        overrides = ["trainer=smoke", f"agent.loss.max_kl={kl}", f"seed={seed}"]
        overrides += ["agent/loss=ppo"] if loss == "ppo" else []
        fake_run(multi, f"{i}_job", overrides, {"agent": "cadrl", "agent/loss": loss},
                 1000.0 + 10 * i)  # fmt: skip
    report_main([str(multi), "--x", "agent.loss.max_kl", "--out", str(tmp_path / "rep")])
    table = (tmp_path / "rep" / "report.md").read_text()
    swept = table.split("## Against agent.loss.max_kl")[1]
    labels = [line.split(" | ")[0].removeprefix("| ") for line in swept.splitlines()
              if line.startswith("| ") and not line.startswith("| label")]  # fmt: skip
    # one line for the TRPO runs (2 values of max_kl), one for PPO; trainer=smoke is common to
    # every run and names nothing
    assert labels == ["cadrl (trpo)", "cadrl (trpo)", "cadrl (ppo)"], swept
    assert "trainer=smoke" not in table
    assert "| cadrl (trpo), agent.loss.max_kl=0.02 | 2 |" in table
    capsys.readouterr()


def test_the_results_table_names_the_agents_row_by_its_loss(tmp_path):
    out = cli(tmp_path, "train", *SMALL, "agent/loss=ppo", "hydra.run.dir=x")
    assert out.returncode == 0, out.stderr[-3000:]
    assert list(table_rows(out.stdout)) == ["cadrl (ppo)"], out.stdout


def test_a_sweeps_job_folders_name_only_what_changes_what_is_learned(sweep):
    names = sorted(p.name for p in sweep.iterdir() if p.is_dir())
    assert names == [
        "0_env.n_sensors=5,seed=0,trainer.total_frames=1000,trainer=smoke",
        "1_env.n_sensors=5,seed=1,trainer.total_frames=1000,trainer=smoke",
    ], names


# -- a budget the batches cannot reach ----------------------------------------------------------
def test_a_budget_that_is_not_whole_batches_is_an_error_naming_both_fields(tmp_path):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=small("trainer.total_frames=4000",
                                                "trainer.frames_per_batch=3000"))  # fmt: skip
    with pytest.raises(ConfigError) as err:
        Experiment(cfg, tmp_path / "run", name="cadrl")
    assert str(err.value) == (
        "trainer.total_frames=4000 is not whole batches of trainer.frames_per_batch=3000: "
        "allowed 3000 or 6000"
    )
    assert not (tmp_path / "run").exists()


# -- the C++ slot kernel ------------------------------------------------------------------------
def test_two_checkouts_share_one_build_of_the_slot_kernel_and_a_build_says_so(tmp_path):
    other = tmp_path / "other_checkout"
    shutil.copytree(REPO / "uav_torchrl", other / "uav_torchrl",
                    ignore=shutil.ignore_patterns("__pycache__"))  # fmt: skip
    cache = tmp_path / "torch_extensions"
    env = {**os.environ, "TORCH_EXTENSIONS_DIR": str(cache), "OMP_NUM_THREADS": "1"}
    code = (
        "from uav_torchrl.envs import slot_kernel; slot_kernel.load(); print(slot_kernel.__file__)"
    )
    first = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True,
                           text=True, timeout=600)  # fmt: skip
    assert first.returncode == 0, first.stderr[-3000:]
    (built,) = cache.rglob("*.so")
    said = [line for line in first.stderr.splitlines() if "slot kernel" in line]
    assert len(said) == 1 and "building" in said[0] and str(built.parent) in said[0], said
    when = built.stat().st_mtime_ns
    second = subprocess.run([sys.executable, "-c", code], cwd=other,
                            env={**env, "PYTHONPATH": str(other)}, capture_output=True,
                            text=True, timeout=600)  # fmt: skip
    assert second.returncode == 0, second.stderr[-3000:]
    assert second.stdout.startswith(str(other)), second.stdout  # the other checkout's module
    assert "slot kernel" not in second.stderr, second.stderr
    assert [p.stat().st_mtime_ns for p in cache.rglob("*.so")] == [when]  # not built again


# -- evaluate checkpoint= -----------------------------------------------------------------------
def test_evaluating_a_checkpoint_prints_the_simple_policies_on_the_same_episodes(sweep, tmp_path):
    job = next(p for p in sorted(sweep.iterdir()) if p.is_dir())
    out = cli(tmp_path, "evaluate", f'checkpoint="{job}"', "eval.episodes=4", "eval.num_envs=4",
              "hydra.run.dir=ev")  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    rows = table_rows(out.stdout)
    assert list(rows) == ["cadrl (trpo)", *REFERENCES], out.stdout
    played = json.loads((tmp_path / "ev" / "eval.json").read_text())["baselines"]
    assert list(played) == list(REFERENCES)
    greedy = cli(tmp_path, "evaluate", "policy=greedy", "env.n_sensors=5", "eval.episodes=4",
                 "eval.num_envs=4", "hydra.run.dir=greedy")  # fmt: skip
    assert greedy.returncode == 0, greedy.stderr[-3000:]
    alone = json.loads((tmp_path / "greedy" / "eval.json").read_text())["metrics"]["cost"]
    assert played["greedy"]["cost"]["mean"] == pytest.approx(alone["mean"], abs=1e-9)


def test_evaluating_a_sweeps_dir_says_so_and_names_its_job_dirs(sweep, tmp_path):
    line = one_line_error(cli(tmp_path, "evaluate", f"checkpoint={sweep}"))
    assert line.startswith(f"error: {sweep} is a sweep's dir, not a run's: give one of its job "
                           "dirs"), line  # fmt: skip
    for job in ("0_env.n_sensors=5,seed=0", "1_env.n_sensors=5,seed=1"):
        assert job in line, line
