PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
# The paper's terrain images live outside the repository; use them when present.
BIPEDNAV_TERRAIN_PATH ?= $(if $(wildcard ../shared/terrains),$(abspath ../shared/terrains),)
export BIPEDNAV_TERRAIN_PATH

.PHONY: setup test test-slow bench clean

setup:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip
	$(BIN)/pip install -e '.[dev,ray]'
	$(BIN)/python -m bipednav_cli.experiment.warm_up

test:
	$(BIN)/python -m pytest -q

test-slow:
	$(BIN)/python -m pytest -q -m slow

bench:
	$(BIN)/python benchmarks/bench_gp.py
	$(BIN)/python benchmarks/bench_gp_fit.py
	$(BIN)/python benchmarks/bench_planning.py
	$(BIN)/python benchmarks/bench_sim.py
	$(BIN)/python benchmarks/bench_episode.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
