# The two commands of the README's quick start:
#   make benchmark   set up and run the main job (classical laws and the shipped agents)
#   make test        set up and run every test (cargo test, the lint, pytest, then pytest again with the rllib extra)
# Each creates the virtual environment .venv if needed and (re)installs the package from this
# checkout: Python dependencies from PyPI, the Rust extension built by maturin.

PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: benchmark test install install-dev rust-test lint py-test py-test-rllib clean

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

# The lint: rustfmt and clippy (warnings are errors) over both crates, ruff over the Python
# (pyproject.toml's [tool.ruff]: pycodestyle, pyflakes, import order, bugbear, pyupgrade; and its
# formatter), mypy
# over the package ([tool.mypy]) and stubtest of the bindings' stub _core.pyi against the module.
lint: install-dev
	cargo fmt --all -- --check
	cargo clippy --release --all-targets -p env-core -p suspension-gym-python -- -D warnings
	$(BIN)/python -m ruff check python tests examples
	$(BIN)/python -m ruff format --check python tests examples
	$(BIN)/python -m mypy
	$(BIN)/python -m mypy.stubtest suspension_gym._core --mypy-config-file pyproject.toml

py-test: install-dev
	$(BIN)/python -m pytest -q

# The suite again in a second venv with the rllib extra: ray pins its own, older gymnasium
# (1.2.2 at ray 2.61), so the tests run against both it and the newest gymnasium (.venv).
RLLIB_VENV ?= .venv-rllib

$(RLLIB_VENV)/bin/python:
	$(PYTHON) -m venv $(RLLIB_VENV)
	$(RLLIB_VENV)/bin/python -m pip install --quiet --upgrade pip

py-test-rllib: $(RLLIB_VENV)/bin/python
	$(RLLIB_VENV)/bin/python -m pip install --quiet ".[dev,rllib]"
	$(RLLIB_VENV)/bin/python -c "import gymnasium, ray; print('rllib venv: gymnasium', gymnasium.__version__, 'ray', ray.__version__)"
	$(RLLIB_VENV)/bin/python -m pytest -q

test: rust-test lint py-test py-test-rllib

clean:
	rm -rf $(VENV) target results
