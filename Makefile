# The two commands of the README's quick start:
#   make benchmark   set up and run the main job (classical laws and the shipped agent)
#   make test        set up and run every test (cargo test + pytest)
# Each creates the virtual environment .venv if needed and (re)installs the package from this
# checkout: Python dependencies from PyPI, the Rust extension built by maturin.

PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: benchmark test install install-dev rust-test py-test clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

install: $(BIN)/python
	$(BIN)/python -m pip install --quiet ".[benchmark]"

install-dev: $(BIN)/python
	$(BIN)/python -m pip install --quiet ".[dev]"

benchmark: install
	$(BIN)/python -m suspension_gym.benchmark --out results

rust-test:
	cargo test --release -p env-core

py-test: install-dev
	$(BIN)/python -m pytest -q

test: rust-test py-test

clean:
	rm -rf $(VENV) target results
