"""The train entry point: every config composes and builds, a smoke run leaves the promised run
dir, a checkpoint resumes to the same metrics, and bad checkpoints are clear errors."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from tests.conftest import CONF_DIR
from uav_torchrl.components import make_agent
from uav_torchrl.errors import ConfigError, TrainingDivergedError
from uav_torchrl.training.checkpoint import CheckpointError
from uav_torchrl.training.experiment import Experiment
from uav_torchrl.training.logging import read_rows

NETS = ["trainer=smoke", "agent.actor.trunk.cells=[32,32]", "agent.critic.cells=[32]"]
SMALL = [*NETS, "env.n_sensors=5", "logger=none"]


def composed(*overrides):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=list(overrides))


@pytest.mark.parametrize(
    "overrides",
    [
        ["agent/loss=trpo"], ["agent/loss=ppo"], ["agent/loss=kl_ppo"], ["agent/loss=a2c"],
        ["agent/loss=reinforce"], ["agent/loss=ppo", "agent/optim=one_pass"],
        ["agent.value_estimator=td_lambda"], ["agent.actor.discrete_head=joint"],
        ["agent.actor.continuous=normal"], ["agent.loss.kl_constraint=joint"],
        ["agent.actor.schedule_head=linear"], ["agent.actor.schedule_head=per_sensor"],
        ["agent.loss.kl_constraint=per_head"], ["agent.loss.fvp=double_backprop"],
        ["env=gym"], ["env=gym", "env.id=Pendulum-v1"], ["trainer=paper"], ["trainer=default"],
        ["logger=csv"], ["logger=wandb"], ["logger=tensorboard"], ["agent=dqn"], ["agent=ddpg"],
        ["agent=pdqn"],
        ["agent=mpdqn"], ["agent=dqn", "agent/target=hard"], ["agent=ddpg", "trainer=paper"],
        ["agent=dqn", "agent.schedule_head=linear"], ["agent=pdqn", "agent.schedule_head=linear"],
        ["agent=ddpg", "agent.schedule_head=linear"],
    ],
)  # fmt: skip
def test_every_config_option_composes_and_builds(overrides):
    cfg = composed(*overrides)
    env = instantiate(cfg.env, batch_size=[2], seed=0, device="cpu")
    agent = make_agent(cfg.agent, env=env, device="cpu")
    td = env.rollout(3, agent.policy)
    assert td.batch_size == (2, 3)


def run(tmp_path, *overrides, name="run", base=SMALL):
    cfg = composed(*base, *overrides)
    return Experiment(cfg, tmp_path / name, name="cadrl")


def test_smoke_run_leaves_metrics_checkpoint_and_eval_json(tmp_path):
    report = run(tmp_path).run()
    run_dir = tmp_path / "run"
    rows = read_rows(run_dir / "metrics.csv", 10**9)
    assert [r["iteration"] for r in rows] == [1, 2, 3, 4]
    assert [r["frames"] for r in rows] == [1000, 2000, 3000, 4000]
    for key in ("train/return", "train/cost", "loss/kl", "loss/critic", "time/fps",
                "env/avg_aoi"):  # fmt: skip
        assert key in rows[0], key
    assert "eval/cost" in rows[1] and "eval/cost" not in rows[0]
    ckpt = torch.load(run_dir / "checkpoints" / "last.pt", weights_only=True)
    assert ckpt["iteration"] == 4 and ckpt["frames"] == 4000
    saved = json.loads((run_dir / "eval.json").read_text())
    assert saved["policy"] == "cadrl" and saved["episodes"] == 4 == report["episodes"]
    assert {"cost", "avg_aoi", "avg_energy", "restoring_frac", "return"} <= set(saved["metrics"])


def test_keep_checkpoints_keeps_the_named_iterations_beside_last_pt(tmp_path):
    run(tmp_path, "trainer.checkpoint_interval=3", "trainer.keep_checkpoints=[2,3]").run()
    kept = sorted(p.name for p in (tmp_path / "run" / "checkpoints").iterdir())
    assert kept == ["iteration_000002.pt", "iteration_000003.pt", "last.pt"]
    ckpt = torch.load(tmp_path / "run" / "checkpoints" / kept[0], weights_only=True)
    last = torch.load(tmp_path / "run" / "checkpoints" / "last.pt", weights_only=True)
    assert (ckpt["iteration"], ckpt["frames"], last["iteration"]) == (2, 2000, 4)
    with pytest.raises(ConfigError, match=r"trainer.keep_checkpoints\[1\]=0 .*allowed an int"):
        run(tmp_path, "trainer.keep_checkpoints=[2,0]", name="bad")


def test_resume_gives_the_metrics_of_an_uninterrupted_run(tmp_path):
    run(tmp_path, name="full").run()
    run(tmp_path, "trainer.total_frames=2000", name="part").run()
    resumed = composed(*SMALL, f"resume={tmp_path / 'part'}")
    Experiment(resumed, tmp_path / "ignored", name="cadrl").run()

    def rows(name):
        return [{k: v for k, v in r.items() if not k.startswith("time/")}
                for r in read_rows(tmp_path / name / "metrics.csv", 10**9)]  # fmt: skip

    assert rows("part") == rows("full")
    a = torch.load(tmp_path / "full" / "checkpoints" / "last.pt", weights_only=True)
    b = torch.load(tmp_path / "part" / "checkpoints" / "last.pt", weights_only=True)
    for key, value in a["agent"]["modules"].items():
        torch.testing.assert_close(b["agent"]["modules"][key], value, rtol=0, atol=0)


def test_resume_mid_episode_with_stagger_gives_the_metrics_of_an_uninterrupted_run(tmp_path):
    # 20 envs x 50 slots: every batch holds half of each episode, and stagger resets half of
    # the envs after the first iteration, so the checkpoint at 2000 frames is mid-episode
    mid = ["trainer.num_envs=20", "trainer.stagger=true"]
    run(tmp_path, *mid, name="full").run()
    run(tmp_path, *mid, "trainer.total_frames=2000", name="part").run()
    saved = torch.load(tmp_path / "part" / "checkpoints" / "last.pt", weights_only=True)
    assert (saved["env_state"]["t"] % 100 != 0).any()  # in flight
    Experiment(composed(*SMALL, *mid, f"resume={tmp_path / 'part'}"), tmp_path / "x").run()

    def rows(name):
        return [{k: v for k, v in r.items() if not k.startswith("time/")}
                for r in read_rows(tmp_path / name / "metrics.csv", 10**9)]  # fmt: skip

    assert [r["train/episodes"] for r in rows("full")] == [0.0, 10.0, 10.0, 10.0]
    assert rows("part") == rows("full")
    bad = dict(saved, env_state={**saved["env_state"], "t": saved["env_state"]["t"][:3]})
    torch.save(bad, tmp_path / "part" / "checkpoints" / "last.pt")
    with pytest.raises(CheckpointError, match=r"in-flight episodes do not fit: env state 't'"):
        Experiment(composed(*SMALL, *mid, f"resume={tmp_path / 'part'}"), tmp_path / "y")


def test_corrupt_and_mismatched_checkpoints_are_clear_errors(tmp_path):
    run(tmp_path, "trainer.total_frames=1000").run()
    ckpt = tmp_path / "run" / "checkpoints" / "last.pt"
    with pytest.raises(CheckpointError, match=r"agent.critic.cells"):
        Experiment(composed(*SMALL, "agent.critic.cells=[16]", f"resume={tmp_path / 'run'}"),
                   tmp_path / "x")  # fmt: skip
    ckpt.write_bytes(ckpt.read_bytes()[:100])
    with pytest.raises(CheckpointError, match="corrupt"):
        Experiment(composed(*SMALL, f"resume={tmp_path / 'run'}"), tmp_path / "x")
    with pytest.raises(CheckpointError, match="does not exist"):
        Experiment(composed(*SMALL, f"resume={tmp_path / 'nothing'}"), tmp_path / "x")


@pytest.mark.parametrize(("name", "value"), [("frames_per_batch", 0), ("num_envs", 3),
                                             ("eval_episodes", -1)])  # fmt: skip
def test_bad_trainer_values_are_clear_errors(tmp_path, name, value):
    with pytest.raises(ValueError, match=f"trainer.{name}|trainer.frames_per_batch"):
        run(tmp_path, f"trainer.{name}={value}")


def test_ppo_loss_swaps_from_the_command_line(tmp_path):
    run(tmp_path, "agent/loss=ppo", "trainer.total_frames=2000", "agent.optim.epochs=2").run()
    rows = read_rows(tmp_path / "run" / "metrics.csv", 10**9)
    assert "loss/objective" in rows[0] and "loss/kl" not in rows[0]


def test_gym_task_trains_and_reports_return(tmp_path):
    run(tmp_path, "env=gym", "trainer.total_frames=2000", base=[*NETS, "logger=none"]).run()
    saved = json.loads((tmp_path / "run" / "eval.json").read_text())
    assert set(saved["metrics"]) == {"return"} and saved["env"]["id"] == "CartPole-v1"


def test_cli_with_wandb_offline_and_sigterm_then_resume_from_the_run_dir_alone(tmp_path):
    run_dir = tmp_path / "cli"
    env = {**os.environ, "HOME": str(tmp_path / "home")}  # wandb must not write to ~
    args = [sys.executable, "-m", "uav_torchrl.train", *NETS, "env.n_sensors=5", "logger=wandb",
            "trainer.total_frames=20000", f"hydra.run.dir={run_dir}"]  # fmt: skip
    proc = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            cwd=tmp_path)  # fmt: skip
    ckpt = run_dir / "checkpoints" / "last.pt"
    deadline = time.time() + 400  # loaded CI cores: the first checkpoint can take minutes
    while not ckpt.exists() and time.time() < deadline:
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    out = proc.communicate(timeout=120)[0].decode()
    assert proc.returncode == 128 + signal.SIGTERM, out
    stopped = torch.load(ckpt, weights_only=True)["frames"]
    assert 0 < stopped < 20000
    assert f"stopped by SIGTERM at iteration {stopped // 1000} ({stopped} of 20000 frames)" in out
    assert f"python -m uav_torchrl.train resume={run_dir}" in out
    assert (run_dir / ".hydra" / "config.yaml").exists() and not (run_dir / "eval.json").exists()
    assert "stopped by SIGTERM" in (run_dir / "train.log").read_text()
    assert list((run_dir / "wandb").glob("offline-run-*/*.wandb")), "wandb wrote no offline run"
    assert not (tmp_path / "home" / ".cache" / "wandb").exists()
    before = sorted(p.name for p in tmp_path.iterdir())
    resumed = subprocess.run(
        [sys.executable, "-m", "uav_torchrl.train", f"resume={run_dir}",
         f"trainer.total_frames={stopped + 1000}", "compare_baselines=false"],
        env=env, capture_output=True, text=True, cwd=tmp_path,
    )  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    assert torch.load(ckpt, weights_only=True)["frames"] == stopped + 1000
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no new run folder
    assert (
        f"resuming {run_dir} at iteration {stopped // 1000}" in (run_dir / "train.log").read_text()
    )
    assert json.loads((run_dir / "eval.json").read_text())["frames"] == stopped + 1000


def test_resume_takes_the_run_config_and_rejects_other_values(tmp_path):
    from uav_torchrl.training.resume import resumed_config

    run(tmp_path, "trainer.total_frames=1000").run()
    groups = ["agent", "agent/loss", "env", "trainer", "logger"]
    overrides = [f"resume={tmp_path / 'run'}", "trainer.total_frames=3000", "logger=csv"]
    cfg, checkpoint = resumed_config(composed(*overrides), overrides, groups)
    assert checkpoint["iteration"] == 1
    assert cfg.trainer.total_frames == 3000 and cfg.logger.backend == "csv"  # may change
    assert cfg.env.n_sensors == 5 and cfg.trainer.frames_per_batch == 1000  # the run's own
    assert cfg.agent.actor.trunk.cells == [32, 32]
    Experiment(cfg, tmp_path / "unused").run()
    assert not (tmp_path / "unused").exists()
    assert read_rows(tmp_path / "run" / "metrics.csv", 10**9)[-1]["frames"] == 3000
    bad = [f"resume={tmp_path / 'run'}", "env.n_sensors=6", "trainer=default"]
    with pytest.raises(CheckpointError) as err:
        resumed_config(composed(*bad), bad, groups)
    message = str(err.value)
    assert "env.n_sensors=6 (the run was trained with 5)" in message
    assert "trainer.num_envs=40 (the run was trained with 10)" in message
    assert "trainer.total_frames" not in message.split(". Only")[0]  # resumable: no conflict
    # budget=<name> is trainer=<name> (a global group with no key of its own): compared as
    # that, not silently dropped; the run's own budget resumes
    groups = [*groups, "budget"]
    for budget, conflict in (("budget=default", True), ("budget=smoke", False)):
        overrides = [f"resume={tmp_path / 'run'}", budget]
        if conflict:
            with pytest.raises(CheckpointError, match=r"trainer\.num_envs=40 \(the run was "
                               r"trained with 10\)"):  # fmt: skip
                resumed_config(composed(*overrides), overrides, groups)
        else:
            cfg, _ = resumed_config(composed(*overrides), overrides, groups)
            assert cfg.trainer.total_frames == 4000  # the smoke preset's budget reaches it


def test_a_non_finite_update_stops_training_and_keeps_the_last_good_checkpoint(tmp_path):
    experiment = run(tmp_path)
    update = experiment.agent.update

    def poisoned(batch):
        metrics = update(batch)
        if experiment.iteration == 2:  # the third update (the count rises after it)
            with torch.no_grad():
                next(experiment.agent.actor.parameters()).fill_(float("nan"))
        return metrics

    experiment.agent.update = poisoned
    expected = (r"non-finite at iteration 3 \(3000 frames\): the agent's parameters.*last good "
                r"checkpoint.*\(iteration 2\)")  # fmt: skip
    with pytest.raises(TrainingDivergedError, match=expected):
        experiment.run()
    ckpt = torch.load(tmp_path / "run" / "checkpoints" / "last.pt", weights_only=True)
    assert ckpt["iteration"] == 2
    assert all(
        v.isfinite().all() for v in ckpt["agent"]["modules"].values() if v.is_floating_point()
    )
    assert [r["iteration"] for r in read_rows(tmp_path / "run" / "metrics.csv", 10**9)] == [1, 2]
    assert not (tmp_path / "run" / "eval.json").exists()


def test_evaluate_cli_runs_a_checkpoint_on_its_env(tmp_path):
    from uav_torchrl.evaluate import run as evaluate

    run(tmp_path, "trainer.total_frames=1000").run()
    ckpt = tmp_path / "run" / "checkpoints" / "last.pt"
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("evaluate", overrides=[f"checkpoint={ckpt}", "eval.episodes=3",
                                             f"eval.output={tmp_path}/ev.json"])  # fmt: skip
    report = evaluate(cfg, "greedy", tmp_path, ["env.sample_rate=0.3"])
    assert report["policy"] == "cadrl" and report["episodes"] == 3
    assert report["env"]["n_sensors"] == 5 and report["env"]["sample_rate"] == 0.3


def test_learning_curve_plot_of_a_run(tmp_path):
    from uav_torchrl.plots import main as plots

    run(tmp_path).run()
    (tmp_path / "run" / "baselines.json").write_text(
        json.dumps({"greedy": {"cost": {"mean": 1000.0, "std": 1.0, "n": 4}}})
    )
    out = tmp_path / "curve.png"
    plots(["learning-curve", str(tmp_path / "run"), "--out", str(out),
           "--baseline", f"other={tmp_path / 'run' / 'eval.json'}"])  # fmt: skip
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_stagger_spreads_the_episodes_over_the_horizon(tmp_path):
    # 4 envs, episodes of 10 slots, batches of 5 slots: without staggering every episode ends in
    # the same batch; with it, the two halves of the envs end theirs in alternate batches
    base = [*SMALL, "env.horizon=10", "trainer.num_envs=4", "trainer.frames_per_batch=20",
            "trainer.total_frames=120", "trainer.eval_interval=100"]  # fmt: skip
    done = {}
    for stagger in (False, True):
        run(tmp_path, f"trainer.stagger={stagger}", name=str(stagger), base=base).run()
        rows = read_rows(tmp_path / str(stagger) / "metrics.csv", 10**9)
        done[stagger] = [r["train/episodes"] for r in rows]
    assert done[False] == [0, 4, 0, 4, 0, 4]
    assert done[True] == [0, 2, 2, 2, 2, 2]
    with pytest.raises(ValueError, match=r"trainer.stagger=true needs .* num_envs=3, T=10"):
        run(tmp_path, "trainer.stagger=true", "trainer.num_envs=3", "trainer.frames_per_batch=15",
            name="bad", base=base)._stagger_groups()  # fmt: skip


def test_resume_reads_keys_a_checkpoint_predates_with_their_old_values(tmp_path):
    from uav_torchrl.training.checkpoint import config_mismatch
    from uav_torchrl.training.resume import ABSENT, RESUMABLE

    now = {"agent": {"actor": {"schedule_head": "auto"}}, "trainer": {"stagger": False}}
    old = {"agent": {"actor": {}}, "trainer": {}}
    assert config_mismatch(old, now, RESUMABLE, ABSENT) == [
        "trained with agent.actor.schedule_head='linear', now 'auto'"
    ]
    now["agent"]["actor"]["schedule_head"] = "linear"  # the override that resumes such a run
    assert config_mismatch(old, now, RESUMABLE, ABSENT) == []
    # a DQN checkpoint from before agent.q_head resumes as the flat head it was trained with
    assert config_mismatch({"agent": {}}, {"agent": {"q_head": "flat"}}, RESUMABLE, ABSENT) == []
    with pytest.raises(ValueError, match=r"trainer.stagger=1 is not a boolean: allowed true or"):
        run(tmp_path, "trainer.stagger=1")
    with pytest.raises(ValueError, match=r"trainer.compile_policy='yes' is not a boolean"):
        run(tmp_path, "trainer.compile_policy=yes")


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # raised inside torch.compile's tracing
def test_compiled_policy_collects_and_trains(tmp_path):
    experiment = run(tmp_path, "trainer.compile_policy=true", "trainer.total_frames=2000")
    assert experiment.collector.compiled_policy
    report = experiment.run()
    rows = read_rows(tmp_path / "run" / "metrics.csv", 10**9)
    assert [r["frames"] for r in rows] == [1000, 2000]
    assert all(torch.isfinite(torch.tensor(r["loss/kl"])) for r in rows)
    assert report["metrics"]["cost"]["n"] == 4


def test_metrics_csv_appends_rows_and_rewrites_for_a_new_column(tmp_path):
    from uav_torchrl.training.logging import MetricsLogger

    logger = MetricsLogger(tmp_path, backend=None)
    logger.log(10, 1, {"a": 1.0})
    logger.log(20, 2, {"a": 2.0})
    logger.log(30, 3, {"a": 3.0, "b": 4.0})  # new column: header rewritten
    logger.log(40, 4, {"a": 5.0})
    lines = (tmp_path / "metrics.csv").read_text().splitlines()
    assert lines == ["frames,iteration,a,b", "10,1,1.0,", "20,2,2.0,", "30,3,3.0,4.0", "40,4,5.0,"]
    with (tmp_path / "metrics.csv").open("a") as f:
        f.write("50,5,6.")  # killed in the middle of a row
    rows = read_rows(tmp_path / "metrics.csv", 10**9)
    assert [r["iteration"] for r in rows] == [1, 2, 3, 4] and rows[2]["b"] == 4.0
    resumed = MetricsLogger(tmp_path, backend=None, rows=rows[:2])  # a checkpoint at 2
    resumed.log(30, 3, {"a": 7.0})
    assert (tmp_path / "metrics.csv").read_text().splitlines()[1:] == [
        "10,1,1.0",
        "20,2,2.0",
        "30,3,7.0",
    ]


def test_curves_average_the_seeds_of_a_multirun_dir_in_one_figure(tmp_path):
    from uav_torchrl.plots import main as plots
    from uav_torchrl.plots import mean_curve
    from uav_torchrl.training.run_names import run_dirs

    for seed, costs in enumerate(([1500.0, 1200.0, 1100.0], [1400.0, 1000.0, 900.0])):
        job = tmp_path / "multi" / f"{seed}_seed={seed}"
        job.mkdir(parents=True)
        lines = ["frames,iteration,eval/cost"]
        lines += [f"{1000 * (i + 1)},{i + 1},{c}" for i, c in enumerate(costs)]
        if seed == 1:
            lines.append("4000,4,800.0")  # only one seed got there: left out of the mean
        (job / "metrics.csv").write_text("\n".join(lines) + "\n")
        (job / "baselines.json").write_text(json.dumps({"greedy": {"cost": {"mean": 1000.0}}}))
    dirs = run_dirs(tmp_path / "multi")
    points, n = mean_curve(dirs, "eval/cost")
    assert n == 2 and [p[:2] for p in points] == [(1000, 1450.0), (2000, 1100.0), (3000, 1000.0)]
    assert points[0][2] == pytest.approx(12.706 * 50.0)  # t_{0.975, 1} sd / sqrt(2), sd = 70.7
    out = tmp_path / "fig3.png"
    run(tmp_path).run()
    plots(["curves", "--run", f"seeds={tmp_path / 'multi'}", "--run", f"one={tmp_path / 'run'}",
           "--out", str(out)])  # fmt: skip
    assert out.read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(SystemExit):
        plots(["curves", "--run", f"none={tmp_path / 'absent'}", "--out", str(out)])


def test_curves_against_minutes_count_the_warm_start_before_the_loop(tmp_path):
    from uav_torchrl.plots import main as plots
    from uav_torchrl.plots import mean_curve

    for seed, elapsed in enumerate((60.0, 120.0)):
        job = tmp_path / "multi" / f"{seed}_seed={seed}"
        job.mkdir(parents=True)
        (job / "metrics.csv").write_text(
            "frames,iteration,eval/cost,warm_start/seconds,time/elapsed\n"
            "2000,0,990.0,30.0,\n"  # the warm-started policy, logged before the loop's clock
            f"4000,1,980.0,,{elapsed}\n"
        )
    points, _ = mean_curve(sorted((tmp_path / "multi").iterdir()), "eval/cost", x="minutes")
    assert [p[:2] for p in points] == [(0.5, 990.0), (pytest.approx(2.0), 980.0)]
    out = tmp_path / "wallclock.png"
    plots(["curves", "--run", f"warm={tmp_path / 'multi'}", "--x", "minutes", "--log-x",
           "--ylim", "900", "1000", "--out", str(out)])  # fmt: skip
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_tensorboard_logger_writes_the_same_metric_names_under_the_run_dir(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run(tmp_path, base=[*SMALL[:-1], "logger=tensorboard"]).run()
    events = sorted((tmp_path / "run" / "tensorboard").rglob("events.out.tfevents.*"))
    assert events, list((tmp_path / "run").rglob("*"))
    scalars = EventAccumulator(str(events[0].parent)).Reload()
    tags = set(scalars.Tags()["scalars"])
    rows = read_rows(tmp_path / "run" / "metrics.csv", 10**9)
    assert {"train/reward", "loss/kl", "eval/cost"} <= tags
    assert tags == {k for r in rows for k in r} - {"frames", "iteration"}
    assert [e.step for e in scalars.Scalars("eval/cost")] == [2000, 4000]  # against frames


def test_a_curve_refuses_runs_whose_configs_differ_beyond_the_seed(tmp_path):
    from uav_torchrl.plots import main as plots

    study = tmp_path / "ablation_loss"
    for job, (loss, seed) in enumerate((("trpo", 0), ("ppo", 0), ("trpo", 1))):
        d = study / f"{job}_agent-loss={loss},seed={seed}"
        (d / ".hydra").mkdir(parents=True)
        (d / ".hydra" / "overrides.yaml").write_text(
            f"- agent/loss={loss}\n- seed={seed}\n- logger=csv\n"
        )
        (d / "metrics.csv").write_text("frames,iteration,eval/cost\n1000,1,1200.0\n")
    out = tmp_path / "c.png"
    with pytest.raises(SystemExit):  # before: TRPO and PPO pooled as three seeds of one curve
        plots(["curves", "--run", f"trpo={study}", "--out", str(out)])
    one = tmp_path / "trpo_only"
    one.mkdir()
    for d in sorted(study.iterdir()):
        if "trpo" in d.name:
            (one / d.name).symlink_to(d)
    plots(["curves", "--run", f"trpo={one}", "--out", str(out)])  # seeds of one config: fine
    assert out.is_file()


def test_a_checkpoint_from_before_the_components_resumes_with_its_agent_choice(tmp_path):
    """A run whose config has the old actor and critic keys (agent.actor.trunk_cells,
    agent.critic.cells without a _target_) resumes with agent=cadrl on the command line, as a
    study launched again passes it, and to the same weights."""
    from uav_torchrl.training.checkpoint import load_checkpoint, save_checkpoint
    from uav_torchrl.training.resume import checkpoint_path, resumed_config

    run(tmp_path, "trainer.total_frames=1000").run()
    path = checkpoint_path(tmp_path / "run")
    payload = torch.load(path, map_location="cpu", weights_only=True)
    agent = payload["config"]["agent"]
    trunk = agent["actor"].pop("trunk")
    agent["actor"].pop("heads")
    agent["actor"].update(trunk_cells=trunk["cells"], activation=trunk["activation"])
    agent["critic"] = {"cells": agent["critic"]["cells"]}
    save_checkpoint(path, payload)
    assert load_checkpoint(path)["config"]["agent"]["actor"]["trunk"]["cells"] == [32, 32]
    overrides = [f"resume={tmp_path / 'run'}", "agent=cadrl", "trainer.total_frames=2000"]
    cfg, _ = resumed_config(composed(*SMALL, *overrides), overrides, ["agent", "trainer"])
    experiment = Experiment(cfg, tmp_path / "unused")
    weights = payload["agent"]["modules"]
    assert all(torch.equal(v, weights[k]) for k, v in experiment.agent.state_dict().items())
    experiment.run()
    assert read_rows(tmp_path / "run" / "metrics.csv", 10**9)[-1]["frames"] == 2000
