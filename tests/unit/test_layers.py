"""The import contracts of ``make lint`` (``[tool.importlinter]`` in pyproject.toml) hold for the
package, and they break, naming what broke, when a module imports round a cycle (also from
inside a function) or from a layer above its own: run on a copy of the package."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
LINT = Path(sys.executable).with_name("lint-imports")


def lint(root: Path) -> subprocess.CompletedProcess:
    env = {"PYTHONPATH": str(root), "PATH": ""}  # this copy, not the installed package
    return subprocess.run([str(LINT), "--no-cache", "--no-logo"], cwd=root, env=env,
                          capture_output=True, text=True, timeout=300)  # fmt: skip


@pytest.fixture
def copy(tmp_path):
    """A copy of the package and its contracts."""
    shutil.copytree(REPO / "uav_torchrl", tmp_path / "uav_torchrl",
                    ignore=shutil.ignore_patterns("__pycache__"))  # fmt: skip
    shutil.copy(REPO / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path


def add_import(module: Path, line: str, in_function: bool = False) -> None:
    code = f"\n\ndef _added():\n    {line}\n" if in_function else f"\n{line}\n"
    module.write_text(module.read_text() + code)


def test_the_package_keeps_its_import_contracts(copy):
    out = lint(copy)
    assert out.returncode == 0, out.stdout[-3000:]
    assert "Contracts: 2 kept, 0 broken." in out.stdout


def test_a_cycle_through_an_import_inside_a_function_breaks_the_contracts(copy):
    # the planner builds on the heuristics; the heuristics importing the planner back (the
    # cycle there was before evaluate_baselines moved to evaluate) is a cycle
    heuristics = copy / "uav_torchrl" / "agents" / "heuristics.py"
    add_import(heuristics, "from uav_torchrl.agents.planner import planner_policy", True)
    out = lint(copy)
    assert out.returncode != 0, out.stdout[-3000:]
    assert "no import cycles between sibling modules, at any depth BROKEN" in out.stdout
    assert "No cycles are allowed in uav_torchrl.agents." in out.stdout


def test_an_import_from_a_higher_layer_breaks_the_layers(copy):
    tasks = copy / "uav_torchrl" / "envs" / "tasks.py"
    add_import(tasks, "import uav_torchrl.training.evaluation")
    out = lint(copy)
    assert out.returncode != 0, out.stdout[-3000:]
    assert "uav_torchrl.envs is not allowed to import uav_torchrl.training:" in out.stdout
    assert "- uav_torchrl.envs.tasks -> uav_torchrl.training.evaluation" in out.stdout
