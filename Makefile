# Make contract: install, test, lint, format, bench, train, clean. Each target installs what it needs.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
TEST_WORKERS ?= auto  # pytest-xdist processes for make test (auto: one per core; 0: in this process)

.PHONY: install test test-slow lint format bench bench-meta bench-train bench-offpolicy train baselines figures clean

$(STAMP): pyproject.toml Makefile
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[dev,ray]'
	touch $(STAMP)

install: $(STAMP)  ## .venv with the pinned stack and the package (editable)

test: install  ## fast test suite (what CI runs), one file per worker process, one torch thread each
	OMP_NUM_THREADS=1 $(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile

test-slow: install  ## learning tests (minutes)
	$(PY) -m pytest -q -m slow

lint: install  ## ruff, and the import layers ([tool.importlinter] in pyproject.toml, docs/layout.md)
	$(PY) -m ruff check uav_torchrl tests
	$(PY) -m ruff format --check uav_torchrl tests
	$(VENV)/bin/lint-imports --no-cache

format: install
	$(PY) -m ruff format uav_torchrl tests
	$(PY) -m ruff check --fix uav_torchrl tests

bench: install  ## env throughput vs a single-env numpy loop; updates docs/benchmarks.md
	$(PY) -m uav_torchrl.bench env --write docs/benchmarks.md

bench-meta: install  ## MLCADRL's meta-iteration at the paper's sizes; updates docs/benchmarks.md
	$(PY) -m uav_torchrl.bench meta --json docs/bench_meta.json --write docs/benchmarks.md

bench-train: install  ## every part of a CADRL iteration and MLCADRL's meta-iteration beside its plain-torch floor, one torch thread; updates docs/benchmarks.md
	OMP_NUM_THREADS=1 $(PY) -m uav_torchrl.bench train --repeats 5 --json docs/bench_train.json --write docs/benchmarks.md

bench-offpolicy: install  ## DQN beside Stable-Baselines3's on CartPole (Zoo settings) and the UAV off-policy agents' frames/s; updates docs/benchmarks.md (about 15 min)
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[bench]'
	OMP_NUM_THREADS=1 $(PY) -m uav_torchrl.bench offpolicy --json docs/bench_offpolicy.json --write docs/benchmarks.md

train: install  ## the main job: CADRL warm-started from the AoI heuristic (agent=cadrl_warm), evaluated beside the AoI heuristics, the planner and random
	$(PY) -m uav_torchrl.train agent=cadrl_warm

baselines: install  ## evaluate the heuristic policies on the default task
	$(PY) -m uav_torchrl.evaluate --multirun policy=greedy,greedy_tuned,random,idle

# make figures [BUDGET=reduced|smoke|default|paper]: the paper's studies (Figs. 3-7) as Hydra
# multiruns (joblib over the local cores), each followed by its report under
# outputs/experiments/<study>/<BUDGET>/report; launched again, it keeps the finished jobs.
BUDGET ?= reduced
EXP := outputs/experiments
# At BUDGET=reduced the off-policy agents' 25k frames measure agents that have barely started
# (docs/experiments.md): Figs. 4-5 then sweep CADRL alone (beside the heuristics and the planner
# on the same episodes), and Fig. 3 shows every agent's curve at the frames it reaches.
SWEEP_AGENTS_reduced := agent=cadrl
figures: install  ## every paper study at BUDGET=reduced and its figures (docs/experiments.md)
	$(PY) -m uav_torchrl.train -m experiment=fig3_convergence budget=$(BUDGET)
	$(PY) -m uav_torchrl.report $(EXP)/fig3_convergence/$(BUDGET)
	$(PY) -m uav_torchrl.train -m experiment=fig4_sensors budget=$(BUDGET) $(SWEEP_AGENTS_$(BUDGET))
	$(PY) -m uav_torchrl.report $(EXP)/fig4_sensors/$(BUDGET) --x env.n_sensors
	$(PY) -m uav_torchrl.train -m experiment=fig5_sample_rate budget=$(BUDGET) $(SWEEP_AGENTS_$(BUDGET))
	$(PY) -m uav_torchrl.report $(EXP)/fig5_sample_rate/$(BUDGET) --x env.sample_rate
	$(PY) -m uav_torchrl.train -m experiment=fig6_tasks budget=$(BUDGET)
	$(PY) -m uav_torchrl.report $(EXP)/fig6_tasks/$(BUDGET) --x agent.tasks_per_iteration
	$(PY) -m uav_torchrl.train -m experiment=fig7_task_change budget=$(BUDGET)
	$(PY) -m uav_torchrl.report $(EXP)/fig7_task_change/$(BUDGET)

clean:
	rm -rf $(VENV) outputs .pytest_cache .ruff_cache *.egg-info
