# Every target creates .venv and installs the project first when needed.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: study test bench lint clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e ".[dev]"
	touch $(STAMP)

study: $(STAMP)
	$(BIN)/tolstack run studies/tolerance.toml --out reports/tolerance

test: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python benchmarks/return_difference.py
	cd benchmarks && ../$(BIN)/python dynamics.py

lint: $(STAMP)
	$(BIN)/ruff check tolstack tests studies benchmarks
	$(BIN)/ruff format --check tolstack tests studies benchmarks

clean:
	rm -rf $(VENV)
