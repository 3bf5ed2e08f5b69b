"""The studies (``conf/experiment/``) as users launch them: every study composes with each of
its sweep values; smoke multiruns through joblib and submitit_local leave per-job outputs that
the report aggregates; a study launched again keeps its finished jobs and resumes a stopped
one; the Optuna sweeper minimises the returned cost; the two-worker collector trains, and
each of its workers draws its own random numbers."""

import functools
import json
import os
import signal
import subprocess
import sys
import time

import pytest
import torch
import yaml
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from torchrl.envs.utils import RandomPolicy

from tests.conftest import CONF_DIR
from uav_torchrl.errors import ConfigError
from uav_torchrl.report import main as report
from uav_torchrl.training.collectors import multi_sync_collector
from uav_torchrl.training.experiment import WORKER_SEED_STRIDE, Experiment, collection_env
from uav_torchrl.training.resume import with_resumable_keys

STUDIES = sorted(p.stem for p in (CONF_DIR / "experiment").glob("*.yaml"))
# CADRL at its smallest: 2000 frames, 4 evaluation episodes, N = 5
NETS = ["agent.actor.trunk.cells=[32,32]", "agent.critic.cells=[32]", "env.n_sensors=5"]
TINY = [*NETS, "trainer.total_frames=2000"]


def train(tmp_path, *args, timeout=600):
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    return subprocess.run([sys.executable, "-m", "uav_torchrl.train", *args], cwd=tmp_path,
                          capture_output=True, text=True, env=env, timeout=timeout)  # fmt: skip


def jobs(sweep):
    return sorted(p for p in sweep.iterdir() if p.is_dir() and (p / "metrics.csv").is_file())


# The studies that continue another's jobs in its folder, and that study.
CONTINUES = {"meta_budget_3000": "meta_budget"}


def test_the_paper_studies_and_ablations_are_all_there():
    assert {"fig3_convergence", "fig4_sensors", "fig5_sample_rate", "fig6_tasks",
            "fig7_task_change", "ablation_loss", "ablation_discrete_head", "ablation_schedule_head",
            "ablation_continuous", "ablation_maml", "ablation_weights", "ablation_solar",
            "optuna_cadrl"} <= set(STUDIES)  # fmt: skip


@pytest.mark.parametrize("study", STUDIES)
def test_every_study_composes_with_each_of_its_sweep_values(study):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=[f"experiment={study}"], return_hydra_config=True)
        # a study that continues another's jobs (meta_budget_3000) has its folder and group
        continued = CONTINUES.get(study)
        assert cfg.logger.group == (continued or study) and cfg.existing == "continue"
        # a validation study carries its own published budget (not budget=...)
        validation = study.startswith("validate_")
        assert (
            cfg.trainer.name == "validation"
            if validation
            else cfg.trainer.name in ("reduced", "default", "paper")
        )
        assert OmegaConf.to_container(cfg.hydra.sweep)["dir"].startswith(
            f"outputs/experiments/{continued or study}/"
        )
        params = cfg.hydra.sweeper.params
        assert params, study
        if study.startswith("optuna"):
            return
        seeds = str(params.seed).split(",")
        if continued:  # some of that study's seeds, trained on
            base = compose("config", overrides=[f"experiment={continued}"],
                           return_hydra_config=True)  # fmt: skip
            assert set(seeds) <= set(str(base.hydra.sweeper.params.seed).split(","))
            assert cfg.trainer.total_frames > base.trainer.total_frames
        else:
            assert "seed" in params and len(seeds) >= 3
        for key, values in params.items():
            for value in str(values).split(","):
                budget = [] if validation else ["budget=smoke"]
                one = compose("config", overrides=[f"experiment={study}", *budget,
                                                   f"{key}={value}"])  # fmt: skip
                assert one.trainer.name == ("validation" if validation else "smoke")
                node = OmegaConf.select(one, key)
                if not OmegaConf.is_config(node) and "/" not in key:  # a value, not a group
                    assert str(node).lower() == value, (key, value)


def test_budget_picks_the_trainer_preset_with_the_agents_own_specialisation():
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        reduced = compose("config", overrides=["agent=dqn", "budget=reduced"])
        paper = compose("config", overrides=["agent=mlcadrl", "budget=paper"])
        smoke = compose("config", overrides=["experiment=fig3_convergence", "budget=smoke"])
    assert reduced.trainer.name == "reduced" and reduced.trainer.total_frames == 25000
    assert reduced.agent.replay.warmup_frames == 5000  # agent_budget/offpolicy_reduced.yaml
    assert paper.trainer.name == "paper"
    assert paper.trainer.total_frames == paper.trainer.frames_per_batch * 2 * 10000
    assert smoke.trainer.total_frames == 4000  # the command line's budget beats the study's


def test_a_joblib_study_writes_its_jobs_reports_them_and_keeps_them_when_launched_again(tmp_path):
    args = ["-m", "experiment=ablation_loss", "budget=smoke", "seed=0", "agent/loss=trpo,ppo",
            *TINY, "logger=wandb", "hydra.sweep.dir=study"]  # fmt: skip
    out = train(tmp_path, *args)
    assert out.returncode == 0, out.stderr[-3000:]
    sweep = tmp_path / "study"
    found = jobs(sweep)
    assert len(found) == 2
    assert "agent-loss=trpo" in found[0].name and "agent-loss=ppo" in found[1].name
    assert not any("experiment=" in p.name or "budget=" in p.name for p in found)  # its folder
    hydra_cfg = yaml.safe_load((found[0] / ".hydra" / "hydra.yaml").read_text())["hydra"]
    assert hydra_cfg["launcher"]["_target_"].endswith("JoblibLauncher")
    for job in found:
        cfg = yaml.safe_load((job / ".hydra" / "config.yaml").read_text())
        assert cfg["logger"]["group"] == "ablation_loss"
        assert (job / "eval.json").is_file() and (job / "baselines.json").is_file()
        assert list((job / "wandb").glob("offline-run-*"))  # offline, under the run dir

    report([str(sweep), "--x", "agent/loss", "--out", str(tmp_path / "rep")])
    table = (tmp_path / "rep" / "report.md").read_text()
    assert " | ppo | 1 | " in table and " | trpo | 1 | " in table
    assert (tmp_path / "rep" / "sweep_agent_loss.pdf").is_file()

    before = {job: (job / "metrics.csv").stat().st_mtime_ns for job in found}
    again = train(tmp_path, *args)
    assert again.returncode == 0, again.stderr[-3000:]
    assert {job: (job / "metrics.csv").stat().st_mtime_ns for job in found} == before
    assert "finished earlier (existing=continue)" in (found[0] / "train.log").read_text()


def test_a_stopped_or_smaller_job_of_a_study_resumes_when_launched_again(tmp_path):
    args = ["experiment=ablation_loss", "budget=smoke", "logger=none", *NETS,
            "compare_baselines=false", "hydra.run.dir=job"]  # fmt: skip
    assert train(tmp_path, *args, "trainer.total_frames=2000").returncode == 0
    (tmp_path / "job" / "eval.json").unlink()  # as if stopped after its last checkpoint
    out = train(tmp_path, *args, "trainer.total_frames=2000")
    assert out.returncode == 0, out.stderr[-3000:]
    assert "resuming" in (tmp_path / "job" / "train.log").read_text()
    assert json.loads((tmp_path / "job" / "eval.json").read_text())["frames"] == 2000
    out = train(tmp_path, *args, "trainer.total_frames=3000")  # the study's budget grew
    assert out.returncode == 0, out.stderr[-3000:]
    assert json.loads((tmp_path / "job" / "eval.json").read_text())["frames"] == 3000


def test_a_study_launched_again_resumes_its_jobs_with_the_budget_its_files_now_give():
    """A budget changed in a preset file (no command-line key) reaches the resumed jobs; what
    is not resumable stays the checkpoint's."""
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        before = compose("config", overrides=["experiment=ablation_loss", "budget=smoke"])
        now = compose("config", overrides=["experiment=ablation_loss", "budget=reduced"])
    resumed = with_resumable_keys(OmegaConf.create(OmegaConf.to_container(before)), now)
    assert resumed.trainer.total_frames == now.trainer.total_frames == 200000
    assert resumed.trainer.eval_interval == now.trainer.eval_interval
    assert resumed.trainer.name == "reduced"
    assert resumed.trainer.num_envs == before.trainer.num_envs != now.trainer.num_envs
    assert resumed.trainer.stagger == before.trainer.stagger


def test_a_submitit_local_multirun_gives_jobs_the_report_aggregates(tmp_path):
    out = train(tmp_path, "-m", "hydra/launcher=submitit_local", "trainer=smoke", *TINY,
                "logger=csv", "seed=0,1", "hydra.sweep.dir=study")  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    found = jobs(tmp_path / "study")
    assert len(found) == 2 and all((job / "eval.json").is_file() for job in found)
    assert (tmp_path / "study" / ".submitit").is_dir()
    report([str(tmp_path / "study"), "--out", str(tmp_path / "rep")])
    rows = (tmp_path / "rep" / "report.md").read_text().splitlines()[2:]
    assert rows[0].split(" | ")[1] == "2"  # one label, its two seeds


def test_a_ray_multirun_gives_jobs_the_report_aggregates(tmp_path):
    """hydra/launcher=ray (the ray extra: hydra-ray-launcher on a local Ray instance) runs a
    two-job study whose jobs the report aggregates, as the joblib and submitit ones."""
    out = train(tmp_path, "-m", "hydra/launcher=ray", "trainer=smoke", *TINY, "logger=csv",
                "seed=0,1", "hydra.sweep.dir=study", "+hydra.launcher.ray.init.num_cpus=2",
                "+hydra.launcher.ray.init.include_dashboard=false")  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    found = jobs(tmp_path / "study")
    assert len(found) == 2 and all((job / "eval.json").is_file() for job in found)
    assert "Started a local Ray instance" in out.stderr
    report([str(tmp_path / "study"), "--out", str(tmp_path / "rep")])
    rows = (tmp_path / "rep" / "report.md").read_text().splitlines()[2:]
    assert rows[0].split(" | ")[1] == "2"  # one label, its two seeds


def test_the_optuna_sweeper_minimises_the_cost_the_runs_return(tmp_path):
    out = train(tmp_path, "-m", "experiment=optuna_cadrl", "budget=smoke", *TINY,
                "hydra.sweeper.n_trials=2", "logger=none", "compare_baselines=false",
                "hydra.sweep.dir=study")  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    result = yaml.safe_load((tmp_path / "study" / "optimization_results.yaml").read_text())
    costs = [json.loads((job / "eval.json").read_text())["metrics"]["cost"]["mean"]
             for job in jobs(tmp_path / "study")]  # fmt: skip
    assert len(costs) == 2
    assert result["best_value"] == pytest.approx(min(costs))
    assert set(result["best_params"]) == {"agent.loss.max_kl", "agent.optim.optimizer.lr",
                                          "agent.lmbda"}  # fmt: skip


def test_a_two_worker_collector_trains_in_a_joblib_job_and_resumes(tmp_path):
    out = train(tmp_path, "-m", "trainer=smoke", *TINY, "logger=none", "compare_baselines=false",
                "trainer.collector=multi_sync", "trainer.workers=2", "seed=0",
                "hydra.sweep.dir=study")  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    (job,) = jobs(tmp_path / "study")
    report_ = json.loads((job / "eval.json").read_text())
    assert report_["frames"] == 2000 and report_["metrics"]["cost"]["n"] == 4
    out = train(tmp_path, f"resume='{job}'", "trainer.total_frames=3000")
    assert out.returncode == 0, out.stderr[-3000:]
    assert json.loads((job / "eval.json").read_text())["frames"] == 3000


def random_moves_of_two_workers(seed: int) -> torch.Tensor:
    """``trainer.collector=multi_sync``'s collector with two workers (its env factories and
    seeds) and a policy drawing uniform actions from torch's RNG; the moves of one batch."""
    cfg = OmegaConf.create({"_target_": "uav_torchrl.envs.make_uav_env", "n_sensors": 5})
    seeds = [seed + (w + 1) * WORKER_SEED_STRIDE for w in range(2)]
    factories = [functools.partial(collection_env, cfg, 2, s, "cpu") for s in seeds]
    policy = RandomPolicy(collection_env(cfg, 2, 0, "cpu").full_action_spec)
    collector = multi_sync_collector(factories, policy, seeds=seeds, frames_per_batch=40,
                                     total_frames=40, device="cpu")  # fmt: skip
    try:
        batch = next(iter(collector))
    finally:
        collector.shutdown()
    assert batch.batch_size == torch.Size([4, 10])  # worker 0's 2 envs, then worker 1's
    return batch["action", "move"]


def test_each_multi_sync_worker_draws_its_own_random_numbers_from_the_runs_seed():
    # unseeded, a worker's torch starts from a seed drawn afresh in each process: the run's
    # exploration noise would differ every time it is launched with the same seed
    moves = random_moves_of_two_workers(seed=0)
    torch.testing.assert_close(moves, random_moves_of_two_workers(seed=0), rtol=0, atol=0)
    assert not torch.equal(moves[:2], moves[2:])
    assert not torch.equal(moves, random_moves_of_two_workers(seed=1))


@pytest.mark.parametrize(
    ("override", "field"),
    [("trainer.workers=3", "trainer.workers"), ("trainer.stagger=true", "trainer.stagger"),
     ("trainer.collector=ray_cluster", "trainer.collector"),
     ("agent=mlcadrl trainer.workers=5", "trainer.collector"),  # I K = 75 envs
     ("agent=cadrl_dr", "trainer.collector")],
)  # fmt: skip
def test_a_collector_setting_that_cannot_work_is_an_error_naming_it(tmp_path, override, field):
    # another agent: N = 20 and that agent's own smoke budget (whole batches of its envs)
    base = [o for o in TINY if "agent=" not in override or not o.startswith(("env.", "trainer."))]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        overrides = ["trainer=smoke", *base, "logger=none", "trainer.collector=multi_sync"]
        cfg = compose("config", overrides=[*overrides, *override.split()])
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        Experiment(cfg, tmp_path / "run", name=override.split()[0].partition("=")[2])


def test_slurms_warning_signal_sigusr2_checkpoints_and_stops_a_run(tmp_path):
    args = [sys.executable, "-m", "uav_torchrl.train", "trainer=smoke", *NETS, "logger=none",
            "trainer.total_frames=40000", "hydra.run.dir=run"]  # fmt: skip
    proc = subprocess.Popen(args, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    ckpt = tmp_path / "run" / "checkpoints" / "last.pt"
    deadline = time.time() + 400  # loaded CI cores: the first checkpoint can take minutes
    while not ckpt.exists() and time.time() < deadline:
        time.sleep(0.2)
    proc.send_signal(signal.SIGUSR2)
    out = proc.communicate(timeout=120)[0].decode()
    assert proc.returncode == 128 + signal.SIGUSR2, out[-2000:]
    assert "stopped by SIGUSR2" in out and not (tmp_path / "run" / "eval.json").exists()
