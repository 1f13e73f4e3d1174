# Each target bootstraps .venv with python3.12 when it is missing.
PYTHON ?= $(shell for p in python3.12 $$HOME/.pyenv/versions/3.12*/bin/python3.12 /usr/local/bin/python3.12 /usr/bin/python3.12; do \
            $$p -c 'import sys; assert sys.version_info[:2] >= (3, 12)' >/dev/null 2>&1 && { echo $$p; break; }; done)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: demo test test-fast test-long bench setup clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	@test -n "$(PYTHON)" || { echo "python3.12 (or newer) not found: install it or run 'make PYTHON=/path/to/python3.12'"; exit 1; }
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --no-compile --upgrade pip
	# --no-compile: byte-compiling every installed module (all of sympy, scipy, pandas...) took
	# 85 of the 126 s of this install (measured); Python compiles what is imported, once.
	$(BIN)/python -m pip install --quiet --no-compile -e '.[test]'
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/bayesaero demo --out reports/demo --force

# The import contracts of pyproject.toml (docs/ARCHITECTURE.md) first: a wrong import fails fast.
# The tests marked long (statistical checks on long posteriors and studies) run in test-long.
test: $(STAMP)
	$(BIN)/lint-imports --no-cache
	$(BIN)/python -m pytest -q -m 'not long' -n 2 --dist loadgroup --no-loadscope-reorder --durations=25

# Unit and reference tests only (not the end-to-end runs marked slow, nor the long ones).
test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m 'not slow and not long'

# The long tier: posteriors of the built-in campaigns, leave-one-trial-out, Dask studies and
# calibration runs, the interrupted sampler, the PyMC sampler's progress, the posterior notebook
# (measured: 19 min on 2 cores with warm caches).
test-long: $(STAMP)
	$(BIN)/python -m pytest -q -m long --durations=25

bench: $(STAMP) test-long
	$(BIN)/python benchmarks/run.py --out benchmarks/results.json
	$(BIN)/python benchmarks/bench_collinearity.py --out benchmarks/collinearity.json
	$(BIN)/python benchmarks/bench_fit.py --out benchmarks/fit.json
	$(BIN)/python benchmarks/bench_bayes.py
	$(BIN)/python benchmarks/bench_timings.py --out benchmarks/timings.json
	$(BIN)/python benchmarks/bench_design.py --out benchmarks/design.json

clean:
	rm -rf $(VENV) reports/demo .pytest_cache
