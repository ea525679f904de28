# The two commands a new user runs: `make demo` (the main job) and `make test` (the suite).
VENV := .venv
PY := $(VENV)/bin/python
export MUJOCO_GL ?= egl
# Test processes (pytest-xdist, whole files per process so module fixtures are built once);
# `make test TEST_WORKERS=0` runs the suite in this process alone.
TEST_WORKERS ?= 2

.PHONY: demo demo-wipe test test-research lint format bench setup clean

setup:
	@./tools/setup_env.sh

demo: setup
	$(PY) tools/demo.py --out runs

demo-wipe: setup
	$(PY) tools/demo_wipe.py --out runs

# The product's tests; `make test-research` runs those of the research apparatus
# (tools/research, tools/bench: marker `research`). CI (.ci/run) runs both.
test: setup
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile --durations=15 -m "not research"

test-research: setup
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile --durations=15 -m research

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: setup
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

bench: setup
	$(PY) tools/bench/bench_sim.py --json runs/bench/sim.json --force

clean:
	rm -rf runs .pytest_cache
