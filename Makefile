# avtflock — two commands on a fresh machine:
#   make run    set up .venv and run the paper's experiment (results/paper/)
#   make test   set up .venv with test extras and run the whole test suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin

.PHONY: run test bench lint docs clean

# pip -qq: errors only (a failed install still says why and stops make).
PIP := $(BIN)/python -m pip install -qq

$(BIN)/python:
	@echo "Creating $(VENV) (first time only) ..."
	$(PYTHON) -m venv $(VENV)
	$(PIP) --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	@echo "Installing avtflock and its dependencies into $(VENV) (a few minutes the first time) ..."
	$(PIP) -e .
	@touch $@

$(VENV)/.installed-test: pyproject.toml | $(BIN)/python
	@echo "Installing avtflock with its test extras into $(VENV) (a few minutes the first time) ..."
	$(PIP) -e ".[test]"
	@touch $@ $(VENV)/.installed

$(VENV)/.installed-docs: pyproject.toml | $(BIN)/python
	@echo "Installing avtflock with its docs extras into $(VENV) (first time only) ..."
	$(PIP) -e ".[docs]"
	@touch $@ $(VENV)/.installed

run: $(VENV)/.installed
	$(BIN)/avtflock run

test: $(VENV)/.installed-test
	$(BIN)/python -m pytest

bench: $(VENV)/.installed  # benchmarks/run.py: tables into benchmarks/results.md (not in test)
	$(BIN)/python benchmarks/run.py
	$(BIN)/python benchmarks/replay.py
	$(BIN)/python benchmarks/threads.py
	$(BIN)/python benchmarks/batch.py
	$(BIN)/python benchmarks/step_overhead.py
	$(BIN)/python benchmarks/profile.py
	-$(BIN)/python benchmarks/perf_profile.py  # needs perf and gdb: skipped (exit 2) without
	$(BIN)/python benchmarks/memory.py

lint: $(VENV)/.installed-test
	$(PIP) ruff
	$(BIN)/ruff check src tests && $(BIN)/ruff format --check src tests

docs: $(VENV)/.installed-docs  # the documentation site (mkdocs.yml, docs/) into site/
	NO_MKDOCS_2_WARNING=1 $(BIN)/python -m mkdocs build --strict --site-dir site

clean:
	rm -rf $(VENV) results .pytest_cache
