"""The evaluation entry point: Hydra composition, the JSON report, and the real CLI."""

import json
import subprocess
import sys

import pytest
from hydra import compose, initialize_config_dir

from tests.conftest import CONF_DIR
from uav_torchrl.envs import UAVEnvConfig
from uav_torchrl.evaluate import run

REPORT_METRICS = {"cost", "avg_aoi", "avg_energy", "restoring_frac", "return"}


def composed(*overrides):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("evaluate", overrides=list(overrides))


def test_env_yaml_values_equal_the_dataclass_defaults():
    env = dict(composed().env)
    env.pop("_target_"), env.pop("_convert_")
    assert env.pop("kernel") == "auto"
    assert UAVEnvConfig.from_dict(env) == UAVEnvConfig()
    assert set(env) == set(UAVEnvConfig().to_dict())


@pytest.mark.parametrize("policy", ["greedy", "greedy_tuned", "greedy_gain", "planner", "random",
                                    "idle"])  # fmt: skip
def test_report_schema(tmp_path, policy):
    cfg = composed(
        f"policy={policy}",
        "eval.episodes=6",
        "eval.num_envs=4",
        "env.n_sensors=5",
        f"eval.output={tmp_path}/out.json",
    )
    report = run(cfg, policy, tmp_path)
    saved = json.loads((tmp_path / "out.json").read_text())
    assert saved == report
    assert (
        set(saved) == {"policy", "episodes", "metrics", "env", "seconds"} and saved["seconds"] > 0
    )
    assert saved["policy"] == policy and saved["episodes"] == 6
    assert set(saved["metrics"]) == REPORT_METRICS
    for stats in saved["metrics"].values():
        assert set(stats) == {"mean", "std", "n"} and stats["n"] == 6
    assert saved["env"]["n_sensors"] == 5 and saved["env"]["dc_position"] == [0.0, 160.0]
    m = saved["metrics"]
    # cost = w1 N avg_aoi + w2 avg_energy, episode by episode, hence for the means too
    assert m["cost"]["mean"] == pytest.approx(
        5 * m["avg_aoi"]["mean"] + 10 * m["avg_energy"]["mean"], rel=1e-4
    )
    assert m["return"]["mean"] == pytest.approx(-m["cost"]["mean"])


def test_bad_env_value_is_a_clear_error(tmp_path):
    cfg = composed("env.solar_prob=1.5", f"eval.output={tmp_path}/x.json")
    with pytest.raises(Exception, match=r"solar_prob=1.5 out of range"):
        run(cfg, "greedy", tmp_path)


def test_cli_writes_eval_json_in_the_run_dir(tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "uav_torchrl.evaluate",
            "eval.episodes=3",
            "env.horizon=20",
            f"hydra.run.dir={tmp_path}",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    report = json.loads((tmp_path / "eval.json").read_text())
    assert report["policy"] == "greedy" and report["env"]["horizon"] == 20
    assert "cost" in out.stdout and (tmp_path / ".hydra" / "config.yaml").exists()
