"""A plain (non-editable) install runs every entry point: the wheel is built from the repository,
installed into a fresh venv, and each entry point is run from another directory."""

import os
import site
import subprocess
import sys
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """A fresh venv holding the built wheel (its dependencies are this test's own: a ``.pth``
    line adds their site-packages as a plain path, so the editable install's finder stays
    out)."""
    tmp = tmp_path_factory.mktemp("wheel")
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(tmp), str(ROOT)],
                   check=True, cwd=tmp)  # fmt: skip
    (wheel,) = tmp.glob("uav_torchrl-*.whl")
    env_dir = tmp / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    python = env_dir / "bin" / "python"
    code = "import sysconfig; print(sysconfig.get_paths()['purelib'])"
    purelib = subprocess.run([python, "-c", code], check=True, capture_output=True, text=True)
    purelib = purelib.stdout.strip()
    Path(purelib, "deps.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    subprocess.run([*pip, "--python", str(python), "install", "--no-deps", "--no-index",
                    str(wheel)], check=True)  # fmt: skip
    return env_dir


def run(installed: Path, where: Path, *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "HYDRA_FULL_ERROR")}
    env["PATH"] = f"{installed / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    return subprocess.run(list(args), cwd=where, env=env, capture_output=True, text=True,
                          timeout=300)  # fmt: skip


def test_wheel_install_runs_train_evaluate_and_plots_from_another_directory(installed, tmp_path):
    python = str(installed / "bin" / "python")
    where = run(
        installed, tmp_path, python, "-c", "import uav_torchrl; print(uav_torchrl.__file__)"
    )
    assert where.stdout.startswith(str(installed)), where  # the wheel, not the checkout
    small = ["trainer=smoke", "trainer.total_frames=2000", "env.n_sensors=5", "env.kernel=torch",
             "agent.actor.trunk.cells=[32]", "agent.critic.cells=[32]", "logger=none"]  # fmt: skip
    train = run(installed, tmp_path, python, "-m", "uav_torchrl.train", *small,
                "hydra.run.dir=run")  # fmt: skip
    assert train.returncode == 0, train.stderr
    assert (tmp_path / "run" / "checkpoints" / "last.pt").exists()
    evaluate = run(installed, tmp_path, "uav-evaluate", "checkpoint=run", "eval.episodes=2",
                   "env.kernel=torch", "eval.output=ev.json")  # fmt: skip
    assert evaluate.returncode == 0, evaluate.stderr
    assert (tmp_path / "ev.json").exists()
    plot = run(installed, tmp_path, "uav-plots", "learning-curve", "run", "--out", "c.png")
    assert plot.returncode == 0, plot.stderr
    episode = run(installed, tmp_path, "uav-plot-episode", "checkpoint=run", "env.kernel=torch",
                  "out=ep.png")  # fmt: skip
    assert episode.returncode == 0, episode.stderr
    assert (tmp_path / "ep.png").exists() and (tmp_path / "ep.pdf").exists()
    report = run(installed, tmp_path, "uav-report", "run", "--out", "rep")
    assert report.returncode == 0 and (tmp_path / "rep" / "report.md").exists(), report.stderr
    meta_test = run(installed, tmp_path, "uav-meta-test", "--help")
    assert meta_test.returncode == 0 and "meta_test" in meta_test.stdout
    assert run(installed, tmp_path, "uav-train", "--help").stdout.startswith(
        "python -m uav_torchrl.train:"
    )
    bench = run(installed, tmp_path, "uav-bench", "--help")
    assert bench.returncode == 0 and "env" in bench.stdout
    kernel = Path(where.stdout.strip()).parent / "envs" / "slot_kernel.cpp"
    assert kernel.is_file()  # env.kernel=cpp builds from the installed source
