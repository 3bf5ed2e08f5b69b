"""MLCADRL through the trainer: a smoke meta-training logs its phases, evaluates on held-out
tasks, checkpoints and resumes exactly; its options compose; meta_test writes its report."""

import json
import logging

import pytest
import torch
from hydra import compose, initialize_config_dir

from tests.conftest import CONF_DIR
from uav_torchrl.training.experiment import Experiment
from uav_torchrl.training.logging import read_rows

TINY = [
    "agent=mlcadrl", "trainer=smoke", "logger=none", "compare_baselines=false",
    "env.n_sensors=3", "env.max_sensors=4", "env.horizon=10",
    "agent.tasks.n_min=2", "agent.tasks.n_max=4", "agent.tasks_per_iteration=3",
    "agent.trajectories=2", "agent.test_tasks.count=2", "trainer.eval_episodes=4",
    "trainer.eval_interval=1", "agent.actor.trunk.cells=[16]", "agent.actor.scorer_cells=[8]",
    "agent.critic.cells=[16]",
]  # fmt: skip


def composed(*overrides):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=[*TINY, *overrides])


def run(tmp_path, *overrides, name="run"):
    return Experiment(composed(*overrides), tmp_path / name, name="mlcadrl")


def rows(path):
    return [{k: v for k, v in r.items() if not k.startswith("time/")}
            for r in read_rows(path / "metrics.csv", 10**9)]  # fmt: skip


def test_smoke_meta_training_logs_each_meta_iteration_and_evaluates_on_held_out_tasks(
    tmp_path, caplog
):
    with caplog.at_level(logging.INFO, logger="uav_torchrl.agents.mlcadrl"):
        report = run(tmp_path).run()
    logged = read_rows(tmp_path / "run" / "metrics.csv", 10**9)
    assert [r["iteration"] for r in logged] == [1, 2]
    assert [r["frames"] for r in logged] == [120, 240]  # two phases of 6 envs x 10 slots
    for key in ("train/cost_pre", "train/cost_post", "train/cost", "loss/inner", "loss/kl",
                "loss/grad_norm", "loss/accepted", "loss/backtracks", "loss/skipped_gradient",
                "loss/skipped_curvature", "time/inner", "time/outer", "time/sample_adapted",
                "time/collect", "eval/cost", "eval/cost_unadapted"):  # fmt: skip
        assert key in logged[-1], key
    assert logged[-1]["train/cost"] == pytest.approx(logged[-1]["train/cost_post"], rel=1e-5)
    assert report["episodes"] == 4 and report["metrics"]["cost"]["n"] == 4
    assert "cost_unadapted" in report["metrics"]
    ckpt = torch.load(tmp_path / "run" / "checkpoints" / "last.pt", weights_only=True)
    assert ckpt["iteration"] == 2 and "task.positions" in ckpt["env_state"]
    counts = ckpt["agent"]["outer_counts"]
    assert counts["iterations"] == 2 and counts["accepted"] + counts["skipped"] <= 2
    summaries = [r for r in caplog.records if "outer TRPO steps over" in r.message]
    assert [r.message.split(":")[0] for r in summaries][-1] == (
        "outer TRPO steps over 2 meta-iterations"
    )  # the final evaluation's line covers the whole run


def test_a_run_that_skips_its_outer_steps_says_so(tmp_path, caplog, monkeypatch):
    from uav_torchrl.meta import trpo

    monkeypatch.setattr(trpo, "natural_step", lambda *args: None)  # no usable curvature
    with caplog.at_level(logging.INFO, logger="uav_torchrl.agents.mlcadrl"):
        run(tmp_path).run()
    logged = read_rows(tmp_path / "run" / "metrics.csv", 10**9)
    assert [r["loss/skipped_curvature"] for r in logged] == [1.0, 1.0]
    assert [r["loss/accepted"] for r in logged] == [0.0, 0.0]
    warned = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert warned and "2 skipped (100.0%" in warned[-1].message
    assert "more than 5% skipped" in warned[-1].message


def test_a_resumed_meta_training_repeats_the_uninterrupted_one(tmp_path):
    run(tmp_path, "trainer.total_frames=360", name="full").run()
    run(tmp_path, "trainer.total_frames=120", name="part").run()
    Experiment(composed("trainer.total_frames=360", f"resume={tmp_path / 'part'}"),
               tmp_path / "x").run()  # fmt: skip
    assert rows(tmp_path / "part") == rows(tmp_path / "full")
    assert len(rows(tmp_path / "full")) == 3


@pytest.mark.parametrize(
    "overrides",
    [["agent.baseline=linear"], ["agent.inner_steps=2"], ["agent.first_order=true"],
     ["agent.vectorize=false"], ["agent.outer.kl_constraint=separate"],
     ["agent.actor.discrete_head=joint", "agent.actor.schedule_head=linear"]],
)  # fmt: skip
def test_every_mlcadrl_option_trains(tmp_path, overrides):
    per_iteration = 180 if "agent.inner_steps=2" in overrides else 120
    run(tmp_path, f"trainer.total_frames={per_iteration}", *overrides).run()
    logged = read_rows(tmp_path / "run" / "metrics.csv", 10**9)
    assert [r["frames"] for r in logged] == [per_iteration]
    assert ("loss/critic" in logged[0]) == ("agent.baseline=linear" not in overrides)


def test_layouts_that_do_not_fit_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match=r"trainer.num_envs=5 out of range: allowed "
                       r"tasks_per_iteration x trajectories = 6"):  # fmt: skip
        run(tmp_path, "trainer.num_envs=5", "trainer.frames_per_batch=50")
    with pytest.raises(ValueError, match=r"trainer.total_frames=180 is not whole iterations of "
                       r"this agent \(2 batches of trainer.frames_per_batch=60\): allowed 120 or "
                       r"240"):  # fmt: skip
        run(tmp_path, "trainer.total_frames=180")
    with pytest.raises(ValueError, match=r"agent.tasks.n_max=6 out of range"):
        run(tmp_path, "agent.tasks.n_max=6")
    with pytest.raises(ValueError, match=r"trainer.eval_episodes=3 out of range: allowed a "
                       r"multiple of agent.test_tasks.count=2"):  # fmt: skip
        run(tmp_path, "trainer.eval_episodes=3")


def meta_test_config(*overrides):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("meta_test", overrides=["meta_test.steps=2", "meta_test.episodes=2",
                                               "meta_test.adapt_seeds=2", *overrides])  # fmt: skip


def test_meta_test_writes_the_adaptation_curve_of_mlcadrl_and_cadrl(tmp_path):
    from uav_torchrl.meta_test import run as meta_test

    run(tmp_path, "trainer.total_frames=120").run()
    cfg = meta_test_config(f"checkpoint={tmp_path / 'run'}", f"meta_test.output={tmp_path}/m.json")
    report = meta_test(cfg, tmp_path)
    saved = json.loads((tmp_path / "m.json").read_text())
    assert saved == report
    assert set(saved) == {"method", "tasks", "protocol", "steps", "heuristics"}
    assert saved["method"] == "mlcadrl" and saved["tasks"] == 2
    assert saved["protocol"]["adapt_seeds"] == 2 and saved["protocol"]["count"] == 2
    assert [s["step"] for s in saved["steps"]] == [0, 1, 2]
    assert [s["frames"] for s in saved["steps"]] == [0, 20, 40]  # K x T per step
    for s in saved["steps"]:
        assert set(s["cost"]) == {"mean", "std", "n"} and s["cost"]["n"] == 8  # 4 x 2 repeats
        assert len(s["per_task"]) == 2 and s["over_tasks"]["n"] == 2
        assert s["change"]["n"] == 2 and len(s["repeats"]) == 2
    assert saved["steps"][0]["change"]["mean"] == 0.0
    assert saved["steps"][0]["repeats"][0] == saved["steps"][0]["repeats"][1]  # same episodes
    assert saved["heuristics"]["greedy_tuned"]["speed"] > 0
    episodes = json.loads((tmp_path / "m_episodes.json").read_text())
    assert len(episodes["steps"]) == 3 and len(episodes["steps"][1]) == 2  # [k][repeat]

    # a CADRL checkpoint adapts the same way on the same tasks; one table holds both
    Experiment(compose_cadrl(), tmp_path / "cadrl", name="cadrl").run()
    cadrl = meta_test_config(f"checkpoint={tmp_path / 'cadrl'}", "meta_test.n_min=2",
                             "meta_test.count=2", f"meta_test.compare=[{tmp_path}/m.json]",
                             f"meta_test.output={tmp_path}/c.json")  # fmt: skip
    other = meta_test(cadrl, tmp_path)
    assert other["method"] == "cadrl"
    assert other["protocol"]["tasks"] == saved["protocol"]["tasks"]
    table = (tmp_path / "meta_test_table.md").read_text().splitlines()
    speed = other["heuristics"]["greedy_tuned"]["speed"]
    assert [row.split(" |")[0] for row in table[2:9]] == [
        "| cadrl (alpha 0.1)", "| mlcadrl (alpha 0.1)", f"| greedy_tuned ({speed:g} m/s)",
        "| greedy_gain", "| planner", "| greedy", "| random",
    ]  # fmt: skip
    # the table alone, from the files
    files = f"meta_test.compare=[{tmp_path}/c.json,{tmp_path}/m.json]"
    alone = meta_test_config("checkpoint=null", files, f"meta_test.output={tmp_path}/t/x.json")
    assert meta_test(alone, tmp_path) is None
    assert (tmp_path / "t" / "meta_test_table.md").read_text().splitlines()[:9] == table[:9]


def compose_cadrl():
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=[
            "agent=cadrl", "trainer=smoke", "logger=none", "compare_baselines=false",
            "env.n_sensors=3", "env.max_sensors=4", "env.horizon=10", "trainer.total_frames=100",
            "trainer.frames_per_batch=100", "agent.actor.trunk.cells=[16]",
            "agent.critic.cells=[16]",
        ])  # fmt: skip


@pytest.mark.parametrize(
    ("overrides", "message"),
    [(["checkpoint=null"], r"checkpoint=None is missing"),
     (["checkpoint=x", "meta_test.adapt_seeds=0"], r"meta_test.adapt_seeds=0 out of range"),
     (["checkpoint=x", "seed=-1"], r"seed=-1 out of range"),
     (["checkpoint=null", "meta_test.compare=[nothing.json]"],
      r"meta_test.compare='nothing.json' is not a file")],
)  # fmt: skip
def test_bad_meta_test_options_name_the_field(tmp_path, overrides, message):
    from uav_torchrl.meta_test import run as meta_test

    with pytest.raises(ValueError, match=message):
        meta_test(meta_test_config(*overrides), tmp_path)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_meta_training_runs_on_cuda_unchanged(tmp_path):
    report = run(tmp_path, "device=cuda", "env.kernel=torch", "trainer.total_frames=120").run()
    assert report["metrics"]["cost"]["n"] == 4
    ckpt = torch.load(tmp_path / "run" / "checkpoints" / "last.pt", weights_only=True)
    assert ckpt["iteration"] == 1


def test_a_warm_started_meta_policy_counts_its_demonstrations_and_trains_whole_iterations(
    tmp_path,
):
    # 6 envs x 10 slots: 1 round of demonstrations is 60 frames, one phase; an iteration is 2
    Experiment(composed("agent=mlcadrl_warm", "trainer.total_frames=240",
                        "agent.warm_start.episodes=6", "agent.warm_start.epochs=2"),
               tmp_path / "run", name="mlcadrl_warm").run()  # fmt: skip
    logged = read_rows(tmp_path / "run" / "metrics.csv", 10**9)
    assert [r["frames"] for r in logged] == [60, 180, 300]  # 240 - 60 rounded up to iterations
    assert logged[0]["warm_start/frames"] == 60 and "eval/cost" in logged[0]
    assert [r["iteration"] for r in logged] == [0, 1, 2]
