# The two commands: `make demo` (the main job) and `make test` (lint, format, import layers, the whole suite).
# Both create .venv in the repository root and install what they need on a fresh machine.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python

.PHONY: demo test benchmark clean

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e ".[test]"
	touch $@

demo: $(VENV)/.installed
	$(PY) -m rllib_damarl.demo

test: $(VENV)/.installed
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/lint-imports
	$(PY) -m pytest -q

benchmark: $(VENV)/.installed
	$(PY) benchmarks/env_overhead.py

clean:
	rm -rf $(VENV) *.egg-info .pytest_cache .hypothesis
