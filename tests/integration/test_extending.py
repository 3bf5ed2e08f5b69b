"""docs/extending.md run verbatim: its file blocks are written into a directory outside the
repository (a user's own package and config dir) and its command blocks run there; each
example's components must be the ones trained, checkpointed and evaluated."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from uav_torchrl.training.logging import read_rows

DOC = Path(__file__).resolve().parents[2] / "docs" / "extending.md"
FENCE = re.compile(r"^```(\w+)(?: (file|example)=(\S+))?\n(.*?)^```$", re.M | re.S)


def blocks() -> tuple[dict[str, str], dict[str, str]]:
    """``({path: text}, {example: commands})`` of the doc's tagged blocks."""
    files, examples = {}, {}
    for _lang, tag, name, body in FENCE.findall(DOC.read_text()):
        if tag == "file":
            files[name] = body
        elif tag == "example":
            examples[name] = body
    return files, examples


FILES, EXAMPLES = blocks()


def test_the_doc_has_every_extension() -> None:
    assert {"critic", "trunk", "env", "gym", "agent", "policy", "torchrl_loss", "loss"} <= set(
        EXAMPLES
    )
    assert "my_conf/agent/reinforce.yaml" in FILES and "my_ext/critics.py" in FILES
    assert "my_ext/losses.py" in FILES and "my_conf/agent/loss/pg.yaml" in FILES
    code = FILES["my_ext/losses.py"].strip().splitlines()
    assert 20 <= len(code) <= 40, len(code)  # a LossModule of one's own in 20-40 lines


@pytest.fixture(scope="module")
def user_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The user's directory: their package and config dir, outside the repository."""
    root = tmp_path_factory.mktemp("user")
    assert DOC.parents[1] not in root.parents
    for name, text in FILES.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root


def run_example(name: str, root: Path) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "WANDB_MODE": "disabled",
           "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}  # fmt: skip
    env.pop("PYTHONPATH", None)
    done = subprocess.run(["bash", "-euo", "pipefail", "-c", EXAMPLES[name]], cwd=root, env=env,
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, f"{name}:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"


def checkpoint(run: Path) -> dict:
    return torch.load(run / "checkpoints" / "last.pt", map_location="cpu", weights_only=False)


def evaluated(root: Path, name: str) -> dict:
    report = json.loads((root / "outputs" / name / "eval.json").read_text())
    assert report["metrics"]
    return report


def test_custom_critic(user_dir: Path) -> None:
    run_example("critic", user_dir)
    saved = checkpoint(user_dir / "outputs" / "critic")
    assert saved["config"]["agent"]["critic"]["_target_"] == "my_ext.critics.ResidualCritic"
    assert "critic.module.skip.weight" in saved["agent"]["modules"]
    assert saved["frames"] == 4000
    assert evaluated(user_dir, "critic_eval")["metrics"]["cost"]["n"] > 0


def test_custom_trunk(user_dir: Path) -> None:
    run_example("trunk", user_dir)
    modules = checkpoint(user_dir / "outputs" / "trunk")["agent"]["modules"]
    norms = [k for k in modules if "trunk.net.1" in k]  # the first block's LayerNorm
    assert norms and modules[norms[0]].shape == (64,)
    assert evaluated(user_dir, "trunk_eval")["metrics"]["cost"]["n"] > 0


def test_custom_env(user_dir: Path) -> None:
    run_example("env", user_dir)
    saved = checkpoint(user_dir / "outputs" / "reach")
    assert saved["config"]["env"]["_target_"] == "my_ext.reach.ReachEnv"
    assert evaluated(user_dir, "reach_eval")["metrics"]["return"]["n"] > 0


def test_custom_gymnasium_id(user_dir: Path) -> None:
    run_example("gym", user_dir)
    saved = checkpoint(user_dir / "outputs" / "gym_reach")
    assert saved["config"]["env"]["id"] == "my_ext.gym_reach:my_ext/Reach-v0"
    assert evaluated(user_dir, "gym_reach")["metrics"]["return"]["n"] > 0


def test_custom_agent(user_dir: Path) -> None:
    run_example("agent", user_dir)
    saved = checkpoint(user_dir / "outputs" / "reinforce")
    assert saved["config"]["agent"]["_target_"] == "my_ext.agents.Reinforce"
    assert saved["frames"] == 6000  # resumed to the larger budget
    assert set(saved["agent"]) == {"modules", "optimizer"}
    assert evaluated(user_dir, "reinforce_eval")["metrics"]["cost"]["n"] > 0


def test_custom_policy(user_dir: Path) -> None:
    run_example("policy", user_dir)
    report = evaluated(user_dir, "circle")
    assert report["policy"] == "circle" and report["metrics"]["cost"]["n"] == 4


def loss_rows(run: Path) -> list[dict]:
    return read_rows(run / "metrics.csv", 10**9)


def test_a_torchrl_loss_from_the_command_line(user_dir: Path) -> None:
    run_example("torchrl_loss", user_dir)
    saved = checkpoint(user_dir / "outputs" / "a2c")
    assert saved["config"]["agent"]["loss"] == {"_target_": "torchrl.objectives.A2CLoss",
                                                "entropy_coeff": 0.001}  # fmt: skip
    assert saved["config"]["agent"]["optim"]["epochs"] == 1  # agent/optim=one_pass
    rows = loss_rows(user_dir / "outputs" / "a2c")
    assert all(isinstance(r["loss/objective"], float) for r in rows) and len(rows) == 4
    assert evaluated(user_dir, "a2c_eval")["metrics"]["cost"]["n"] > 0


def test_a_loss_module_of_ones_own(user_dir: Path) -> None:
    run_example("loss", user_dir)
    for run in ("pg", "pg_cartpole"):  # the UAV task's hybrid action, CartPole's categorical
        saved = checkpoint(user_dir / "outputs" / run)
        assert saved["config"]["agent"]["loss"]["_target_"] == "my_ext.losses.PolicyGradient"
        assert saved["config"]["agent"]["optim"]["minibatch_size"] == 500  # its file's choice
        rows = loss_rows(user_dir / "outputs" / run)
        for key in ("loss/policy", "loss/value", "loss/entropy"):
            assert all(isinstance(r[key], float) for r in rows), key
    assert evaluated(user_dir, "pg_eval")["metrics"]["cost"]["n"] > 0
