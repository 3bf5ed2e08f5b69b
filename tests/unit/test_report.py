"""The report of train runs: labels from the overrides, seeds grouped, the tidy CSV, the table's
numbers and the figure, on synthetic run dirs."""

import csv
import json

import pytest

from uav_torchrl.report import gather, main
from uav_torchrl.training.run_names import labels, overrides_of


def fake_run(root, name, overrides, costs, final, baselines=None):
    run = root / name
    (run / ".hydra").mkdir(parents=True)
    (run / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in overrides))
    lines = ["frames,iteration,eval/cost"] + [f"{1000 * (i + 1)},{i + 1},{c}"
                                              for i, c in enumerate(costs)]  # fmt: skip
    (run / "metrics.csv").write_text("\n".join(lines) + "\n")
    metrics = {m: {"mean": v, "std": 1.0, "n": 20} for m, v in final.items()}
    (run / "eval.json").write_text(json.dumps({"policy": "x", "episodes": 20, "metrics": metrics}))
    if baselines:
        played = {k: {"cost": {"mean": v, "std": 1.0, "n": 20}} for k, v in baselines.items()}
        (run / "baselines.json").write_text(json.dumps(played))
    return run


def test_the_report_groups_seeds_by_their_overrides_and_writes_csv_table_and_figure(tmp_path):
    multi = tmp_path / "multi"
    for seed, (c, f) in enumerate(((1500.0, 1100.0), (1400.0, 1000.0))):
        overrides = ["agent=dqn", f"seed={seed}", "logger=csv"]
        fake_run(multi, f"{seed}_agent=dqn,seed={seed}", overrides, [c, f],
                 {"cost": f, "avg_aoi": 20.0}, {"greedy": 1200.0 + seed})  # fmt: skip
    fake_run(multi, "2_agent=pdqn,seed=0", ["agent=pdqn", "seed=0"], [1300.0, 900.0],
             {"cost": 900.0}, {"greedy": 1200.0})  # fmt: skip
    runs = sorted(p for p in multi.iterdir())
    assert labels(runs)[multi / "1_agent=dqn,seed=1"] == "agent=dqn"
    assert overrides_of(multi / "1_agent=dqn,seed=1")[1] == 1
    groups = gather([multi])
    assert {k: len(v) for k, v in groups.items()} == {"agent=dqn": 2, "agent=pdqn": 1}

    main([str(multi), "--out", str(tmp_path / "rep")])
    with (tmp_path / "rep" / "runs.csv").open() as f:
        rows = list(csv.DictReader(f))
    finals = {(r["label"], r["seed"]): r["value"] for r in rows if r["metric"] == "final/cost"}
    assert finals == {("agent=dqn", "0"): "1100.0", ("agent=dqn", "1"): "1000.0",
                      ("agent=pdqn", "0"): "900.0"}  # fmt: skip
    assert any(r["metric"] == "baseline/greedy/cost" for r in rows)
    table = (tmp_path / "rep" / "report.md").read_text()
    # dqn: mean 1050, half-width t_{0.975,1} * sd / sqrt 2 = 12.706 * 50
    assert f"| agent=dqn | 2 | 1050.0 ± {12.706 * 50:.1f} | 20.0 ± 0.0 |  |  | 1200.5 ± " in table
    assert "| agent=pdqn | 1 | 900.0 |  |  |  | 1200.0 |" in table
    for suffix in (".png", ".pdf"):
        assert (tmp_path / "rep" / f"eval_cost{suffix}").stat().st_size > 0


def test_the_report_lists_a_sweeps_labels_in_the_order_of_hydras_job_numbers(tmp_path):
    # Hydra numbers its jobs 0..N-1: by name, "10_..." would come before "3_..." and the table
    # would list N = 8, 20, 24, 12, 16.
    multi = tmp_path / "multi"
    for job, n in enumerate((8, 12, 16, 20, 24)):
        for seed in range(3):
            number = 3 * job + seed
            fake_run(multi, f"{number}_env.n_sensors={n},seed={seed}",
                     [f"env.n_sensors={n}", f"seed={seed}"], [1.0], {"cost": 1.0})  # fmt: skip
    assert list(gather([multi])) == [f"env.n_sensors={n}" for n in (8, 12, 16, 20, 24)]


def test_a_dir_without_runs_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main([str(tmp_path)])
    assert "neither a run dir nor a multirun dir" in capsys.readouterr().err


def test_a_sweep_report_puts_the_final_metrics_against_the_swept_key(tmp_path):
    multi = tmp_path / "multi"
    for n in (12, 8):  # written out of order: the table and figure sort the values
        for seed in (0, 1):
            for agent, cost in (("cadrl", 900.0), ("dqn", 1500.0)):
                overrides = [f"env.n_sensors={n}", f"agent={agent}", f"seed={seed}"]
                fake_run(multi, f"{agent}_{n}_{seed}", overrides, [cost + 100, cost + n + seed],
                         {"cost": cost + n + seed, "avg_aoi": 10.0 + n},
                         {"greedy": 1000.0 + n, "greedy_tuned": 950.0 + n})  # fmt: skip
    fake_run(multi, "unfinished", ["agent=cadrl", "env.n_sensors=16"], [1.0], {})
    (multi / "unfinished" / "eval.json").unlink()
    main([str(multi), "--x", "env.n_sensors", "--out", str(tmp_path / "rep")])
    text = (tmp_path / "rep" / "report.md").read_text()
    rows = [
        r for r in text.split("## Against env.n_sensors")[1].splitlines() if r.startswith("| a")
    ]
    cells = [[c.strip() for c in r.strip("|").split("|")] for r in rows]
    assert [(c[0], c[1], c[2]) for c in cells] == [
        ("agent=cadrl", "8", "2"), ("agent=cadrl", "12", "2"),
        ("agent=dqn", "8", "2"), ("agent=dqn", "12", "2"),
    ]  # fmt: skip
    assert cells[0][3].startswith("908.5 ± ")  # the mean over seeds 908, 909
    assert cells[0][4] == "18.0 ± 0.0"  # avg AoI
    assert cells[1][-2:] == ["1012.0 ± 0.0", "962.0 ± 0.0"]  # the heuristics at N = 12
    for suffix in ("png", "pdf"):
        assert (tmp_path / "rep" / f"sweep_env.n_sensors.{suffix}").stat().st_size > 1000


def test_a_sweep_over_a_key_no_run_sets_names_the_key(tmp_path, capsys):
    fake_run(tmp_path / "multi", "a", ["agent=dqn", "seed=0"], [1.0], {"cost": 1.0})
    with pytest.raises(SystemExit):
        main([str(tmp_path / "multi"), "--x", "env.sample_rate"])
    assert "sets env.sample_rate=" in capsys.readouterr().err


def test_a_report_of_gymnasium_runs_tables_their_return(tmp_path):
    for seed, ret in enumerate((0.97, 0.99)):
        run = fake_run(tmp_path / "multi", f"{seed}_seed={seed}", [f"seed={seed}"], [1.0],
                       {"return": ret})  # fmt: skip
        (run / "metrics.csv").write_text(f"frames,iteration,eval/return\n1000,1,{ret}\n")
    main([str(tmp_path / "multi"), "--out", str(tmp_path / "rep"), "--metric", "eval/return"])
    table = (tmp_path / "rep" / "report.md").read_text()
    assert "| label | n | return |" in table and "| defaults | 2 | 0.980 ± 0.127 |" in table
