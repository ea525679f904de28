# The two commands a new user runs: `make demo` (the main job) and `make test` (the suite).
VENV := .venv
PY := $(VENV)/bin/python
export MUJOCO_GL ?= egl

.PHONY: demo test lint format bench setup clean

setup:
	@./tools/setup_env.sh

demo: setup
	$(PY) tools/demo.py --out runs

test: setup
	$(PY) -m pytest -q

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
