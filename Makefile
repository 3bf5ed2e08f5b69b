# Make contract: install, test, lint, format, bench, train, clean. Each target installs what it needs.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: install test test-slow lint format bench bench-meta train baselines clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)  ## .venv with the pinned stack and the package (editable)

test: install  ## fast test suite (what CI runs)
	$(PY) -m pytest -q

test-slow: install  ## learning tests (minutes)
	$(PY) -m pytest -q -m slow

lint: install
	$(PY) -m ruff check uav_torchrl tests
	$(PY) -m ruff format --check uav_torchrl tests

format: install
	$(PY) -m ruff format uav_torchrl tests
	$(PY) -m ruff check --fix uav_torchrl tests

bench: install  ## env throughput vs a single-env numpy loop; updates docs/benchmarks.md
	$(PY) -m uav_torchrl.bench env --write docs/benchmarks.md

bench-meta: install  ## MLCADRL's meta-iteration at the paper's sizes; updates docs/benchmarks.md
	$(PY) -m uav_torchrl.bench meta --json docs/bench_meta.json --write docs/benchmarks.md

train: install  ## the main job: CADRL on the default task, evaluated beside both AoI heuristics and random
	$(PY) -m uav_torchrl.train

baselines: install  ## evaluate the heuristic policies on the default task
	$(PY) -m uav_torchrl.evaluate --multirun policy=greedy,greedy_tuned,random,idle

clean:
	rm -rf $(VENV) outputs .pytest_cache .ruff_cache *.egg-info
