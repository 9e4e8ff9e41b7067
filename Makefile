# Two entry points (see README): `make run` (the main job on the virtual rig) and `make test`.
# Both create .venv and install the project on first use; only Python 3.11 and make are needed.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
RUN_ARGS ?=

.PHONY: run test test-busy lint bench mutation clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/sea-hil experiment paper $(RUN_ARGS)

test: $(STAMP)
	$(BIN)/python -m pytest -q

# the suite beside 3 CPU-bound processes and a second copy of the wall-clock tests in a loop
# (tools/test_busy.py; docs/testing.md): what a developer's busy machine does to CI
test-busy: $(STAMP)
	$(BIN)/python tools/test_busy.py

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/lint-imports
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/python tools/bench.py
	$(BIN)/sea-hil experiment envelope --out runs/bench-envelope

# Mutation testing of the safety core (docs/testing.md): not in CI, ~20 min on 2 shared cores;
# `make mutation MODULE=supervisor` for one module (names: tools/mutation.py --help).
mutation: $(STAMP)
	nice -n 10 $(BIN)/python tools/mutation.py $(if $(MODULE),--module $(MODULE))

clean:
	rm -rf $(VENV) runs .pytest_cache
