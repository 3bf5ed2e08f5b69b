"""``trainer.collector=ray``: TorchRL's ``RayCollector`` over two local Ray actors gives the
single collector's ``[num_envs, T]`` batches, every worker acts with the weights (and the
off-policy agents' exploration state) of the last update, CADRL and DQN train and a run
resumes, a failed worker's own error comes back in one line, and no Ray instance outlives a
run. Each test starts a Ray instance (about 10-20 s here)."""

from __future__ import annotations

import copy
import functools
import json
import os
import signal
import subprocess
import sys
import time

import pytest
import torch
from hydra import compose, initialize_config_dir
from tensordict import TensorDict
from tqdm import tqdm

from tests.conftest import CONF_DIR
from uav_torchrl.components import make_agent
from uav_torchrl.errors import ConfigError
from uav_torchrl.training.collectors import ray_collector
from uav_torchrl.training.experiment import WORKER_SEED_STRIDE, Experiment, collection_env

ray = pytest.importorskip("ray")

NETS = ["agent.actor.trunk.cells=[32,32]", "agent.critic.cells=[32]", "env.n_sensors=5"]
RAY = ["trainer=smoke", "logger=none", "trainer.collector=ray", "trainer.workers=2"]
DQN = ["agent=dqn", "agent.q_cells=[32]", "agent.grid.speed_levels=3",
       "agent.grid.turn_levels=3", "env.n_sensors=5"]  # fmt: skip


def composed(*overrides: str):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=list(overrides))


@pytest.fixture(autouse=True)
def no_ray_left():
    yield
    assert not ray.is_initialized(), "a Ray instance outlived the test"


def consume(exp: Experiment, batches) -> TensorDict:
    """One collected batch through the trainer's update → weight sync; returns the batch."""
    batch = next(batches)
    exp._consume(batch, time.perf_counter(), tqdm(disable=True))
    return batch


def worker_states(exp: Experiment) -> list[TensorDict]:
    return [TensorDict.from_module(p).data for p in exp.collector.get_distant_attr("policy")]


def test_after_an_update_every_ray_worker_acts_with_the_new_weights(tmp_path):
    exp = Experiment(composed(*RAY, *NETS), tmp_path / "run", name="cadrl")
    try:
        batches = exp._batches()
        before = copy.deepcopy(exp.agent.policy)
        first = consume(exp, batches)
        # the single collector's layout: worker 0's 5 envs, then worker 1's, seeded as multi_sync's
        assert first.batch_size == torch.Size([10, 100])
        for w in range(2):
            env = collection_env(exp.cfg.env, 5, exp.cfg.seed + (w + 1) * WORKER_SEED_STRIDE, "cpu")
            torch.testing.assert_close(first[5 * w : 5 * (w + 1), 0]["observation"],
                                       env.reset()["observation"])  # fmt: skip
        second = next(batches)
        # the distribution each worker sampled from is the updated policy's on its inputs
        inputs = second.select("observation", "schedule_mask")
        now, then = exp.agent.policy(inputs.clone())["params"], before(inputs.clone())["params"]
        for key in (("move", "loc"), ("move", "scale"), ("schedule", "logits")):
            torch.testing.assert_close(second["params", *key], now[key], atol=1e-5, rtol=1e-5)
            assert not torch.allclose(second["params", *key], then[key], atol=1e-4)
        driver = TensorDict.from_module(exp.agent.policy).data
        assert all((s == driver).all() for s in worker_states(exp))
    finally:
        exp.collector.shutdown()


def test_dqn_trains_with_ray_workers_that_hold_its_exploration_state(tmp_path):
    exp = Experiment(composed(*RAY, *DQN), tmp_path / "run", name="dqn")
    batches = exp._batches()
    first_eps = float(exp.agent.exploration[0].eps)
    for _ in range(2):  # the second batch trains the Q-network (warm-up: 1000 frames)
        consume(exp, batches)
    driver = TensorDict.from_module(exp.agent.policy).data
    assert float(exp.agent.exploration[0].eps) < first_eps
    assert all((s == driver).all() for s in worker_states(exp))  # the annealed eps included
    report = exp.run()  # the rest of the smoke budget; shuts the workers and Ray down
    assert report["frames"] == 4000 and report["metrics"]["cost"]["n"] == 4


def _started_ray_run(tmp_path, frames):
    """A Ray run of ``frames`` in ``tmp_path/run``, its own session, once its first checkpoint
    is written: ``(its command, its process)``."""
    args = [sys.executable, "-m", "uav_torchrl.train", *RAY, *NETS, "compare_baselines=false"]
    proc = subprocess.Popen([*args, f"trainer.total_frames={frames}", "hydra.run.dir=run"],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            start_new_session=True)  # fmt: skip
    ckpt = tmp_path / "run" / "checkpoints" / "last.pt"
    deadline = time.time() + 300
    while not ckpt.exists() and time.time() < deadline:
        time.sleep(0.2)
    return args, proc


def test_a_sigterm_to_all_of_a_ray_runs_processes_stops_it_resumably(tmp_path):
    """Slurm's SIGTERM reaches every process of a job, the Ray workers' too: the run keeps the
    iterations it completed, exits 143 and leaves no process behind; a resume finishes it."""
    args, proc = _started_ray_run(tmp_path, 40000)
    os.killpg(proc.pid, signal.SIGTERM)
    out = proc.communicate(timeout=120)[0].decode()
    assert proc.returncode == 128 + signal.SIGTERM, out[-2000:]
    assert "stopped by SIGTERM" in out
    deadline = time.time() + 30
    while time.time() < deadline:  # Ray's own processes (raylet, GCS, workers) are gone too
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.5)
    else:
        pytest.fail("processes of the run's group outlived it")
    frames = torch.load(tmp_path / "run" / "checkpoints" / "last.pt", weights_only=False)["frames"]
    done = subprocess.run([*args, "resume=run", f"trainer.total_frames={frames + 1000}"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads((tmp_path / "run" / "eval.json").read_text())
    assert report["frames"] == frames + 1000 and report["metrics"]["cost"]["n"] == 4


def test_a_failed_ray_worker_raises_its_own_error_in_one_line():
    cfg = composed(*RAY, *NETS)
    broken = cfg.env.copy()
    broken.n_sensors = -1  # the UAV env's config refuses it, in worker 1 only
    factories = [functools.partial(collection_env, env, 5, seed, "cpu")
                 for env, seed in ((cfg.env, 1), (broken, 2))]  # fmt: skip
    policy = make_agent(cfg.agent, env=collection_env(cfg.env, 5, 0, "cpu"), device="cpu").policy
    with pytest.raises(ValueError) as caught:  # one the user can fix: train exits 2
        ray_collector(factories, policy, seeds=[1, 2], address="local", cpus_per_worker=1,
                      frames_per_batch=1000, total_frames=2000, device="cpu")  # fmt: skip
    message = str(caught.value)
    assert "\n" not in message and caught.value.__cause__ is None
    assert message.startswith("trainer.collector=ray: worker 1 failed: ConfigError: n_sensors=-1")


@pytest.mark.parametrize(
    ("override", "field"),
    [("trainer.ray.cpus_per_worker=0", "trainer.ray.cpus_per_worker"),
     ("trainer.ray.address=''", "trainer.ray.address"),
     ("device=cuda", "device"),
     ("trainer.stagger=true", "trainer.stagger"),
     ("agent=cadrl_dr", "trainer.collector")],
)  # fmt: skip
def test_a_ray_setting_that_cannot_work_is_an_error_naming_it(tmp_path, override, field):
    nets = [] if override.startswith("agent=") else NETS  # cadrl_dr sizes its own tasks
    cfg = composed(*RAY, *nets, override)
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        Experiment(cfg, tmp_path / "run", name=override.partition("=")[2])


def test_without_ray_installed_the_ray_collector_is_an_error_naming_the_extra(
    tmp_path, monkeypatch
):
    cfg = composed(*RAY, *NETS)
    monkeypatch.setattr("importlib.util.find_spec", lambda name, *args: None)
    with pytest.raises(
        ConfigError, match=r"trainer\.collector='ray' needs the ray package.*\[ray\]"
    ):
        Experiment(cfg, tmp_path / "run", name="cadrl")


def test_a_ray_worker_killed_mid_run_stops_the_run_at_once_with_a_checkpoint(tmp_path):
    """A worker lost on a cluster (SIGKILL here): the run checkpoints its last complete iteration
    and exits 4 with the resume command within seconds, not after the weight sync's time-out;
    the resume finishes it."""
    args, proc = _started_ray_run(tmp_path, 400000)
    workers = subprocess.run(["pgrep", "-s", str(proc.pid), "-f", "ray::RayWorker"],
                             capture_output=True, text=True).stdout.split()  # fmt: skip
    assert workers, "no Ray worker found"
    os.kill(int(workers[0]), signal.SIGKILL)
    killed = time.time()
    out = proc.communicate(timeout=240)[0].decode()
    assert proc.returncode == 4, out[-3000:]
    assert time.time() - killed < 60, "the run waited for a time-out"
    line = next(ln for ln in out.splitlines() if ln.startswith("error: "))
    assert "trainer.collector=ray" in line and "resume=" in line and "checkpoint" in line
    frames = torch.load(tmp_path / "run" / "checkpoints" / "last.pt", weights_only=False)["frames"]
    assert f"({frames} frames)" in line
    done = subprocess.run([*args, "resume=run", f"trainer.total_frames={frames + 1000}"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads((tmp_path / "run" / "eval.json").read_text())
    assert report["frames"] == frames + 1000
