# Every target creates .venv and installs the project first when needed.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: study test bench lint clean examples

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e ".[dev]"
	@echo "compiling the dynamics for 1 to 5 stages (once; numba caches them)"
	$(BIN)/python -c "from tolstack.dynamics.kernel_run import prepare; [prepare(n) for n in range(1, 6)]"
	touch $(STAMP)

study: $(STAMP)
	$(BIN)/tolstack run studies/tolerance.toml --out reports/tolerance

# the small finished study that ships for the README and the notebook
examples: $(STAMP)
	rm -rf examples/results/small
	$(BIN)/tolstack run examples/small.toml --out examples/results/small --no-report --no-progress
	rm -r examples/results/small/chunks examples/results/small/.lock
	rm -r examples/results/small/classes/*/chunks examples/results/small/classes/*/.lock

test: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python benchmarks/return_difference.py
	cd benchmarks && ../$(BIN)/python dynamics.py
	cd benchmarks && ../$(BIN)/python runout_ab.py
	cd benchmarks && ../$(BIN)/python friction.py
	cd benchmarks && ../$(BIN)/python events.py

lint: $(STAMP)
	$(BIN)/ruff check tolstack tests studies benchmarks
	$(BIN)/ruff format --check tolstack tests studies benchmarks

clean:
	rm -rf $(VENV)
	find tolstack benchmarks -name __pycache__ -prune -exec rm -rf {} +
