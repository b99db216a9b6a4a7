# Quick start: `make demo` (set up and run the bundled example), `make test` (set up and run the checks).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint typecheck unit bench setup clean

# compileall: the bytecode is written once, so no run compiles it again (even with PYTHONDONTWRITEBYTECODE set)
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	$(BIN)/planner warmup
	$(BIN)/python -m compileall -q planner
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/planner demo --figures docs/images

lint: $(STAMP)
	$(BIN)/ruff check planner tests benchmarks examples
	$(BIN)/ruff format --check planner tests benchmarks examples

typecheck: $(STAMP)
	$(BIN)/mypy

unit: $(STAMP)
	$(BIN)/python -m pytest -q

test: lint typecheck unit

# missions.py --cli: the `planner plan` command itself, in fresh interpreters, beside the in-process plan
bench: $(STAMP)
	for b in benchmarks/*.py; do a=; [ $$b = benchmarks/missions.py ] && a=--cli; $(BIN)/python $$b $$a || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info
