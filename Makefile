# `make help` lists the targets. The README's quick start is `make benchmark` and `make test`;
# each sets up what it needs from a fresh clone: the build tools (requirements/tools.txt) in
# .venv-tools, the extension's wheel built once (target/wheel), and the venvs with their locked
# dependencies (requirements/*.txt, refreshed by `make lock`) and that wheel.

PYTHON ?= python3
VENV ?= .venv
RLLIB_VENV ?= .venv-rllib
TOOLS ?= .venv-tools
# pytest-xdist workers of the main suite (this machine has 2 cores).
JOBS ?= 2
# The cargo profile of the builds: release (what the benchmark measures), ci for make test
# (Cargo.toml: the same numbers, half the compile time).
CARGO_PROFILE ?= release
test: CARGO_PROFILE = ci
# The recorded reports (baselines/results) are reproduced bit for bit on the BLAS kernel they
# were made on: the clipped LQR's and LQG's designs are solved with scipy, whose OpenBLAS picks
# its kernels by CPU, and the full car's filter gain moves by 1.7e-6 relative between the
# Haswell kernel (AMD Zen, and Intel without AVX-512) and the SkylakeX one (Intel with AVX-512).
# Every x86-64 CPU with AVX2 runs the Haswell kernel. env-core's own designs
# (env_core::design: the same number on every CPU) are to replace this, with the reports
# regenerated.
export OPENBLAS_CORETYPE ?= Haswell

BIN := $(VENV)/bin
UV := $(TOOLS)/bin/uv
MATURIN := $(TOOLS)/bin/maturin
WHEEL_DIR := target/wheel
UV_INSTALL = $(UV) pip install --quiet --python

.DEFAULT_GOAL := help
.PHONY: help benchmark test install install-dev install-rllib wheel rust-test lint docs py-test py-test-rllib readme-table lock clean

help: ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk 'BEGIN {FS = ":.*## "}; {printf "  make %-14s %s\n", $$1, $$2}'

benchmark: install ## set up and run the benchmark (the classical laws, the shipped agents, the bounds) into results/
	$(BIN)/python -m suspension_gym.benchmark --out results

test: rust-test lint docs py-test py-test-rllib ## set up and run every test: cargo test, the lint, the docs build, pytest in both venvs

$(UV): requirements/tools.txt
	$(PYTHON) -m venv $(TOOLS)
	$(TOOLS)/bin/python -m pip install --quiet -r requirements/tools.txt
	touch $(UV)

wheel: $(UV) ## build the extension's wheel once (target/wheel), installed in every venv
	rm -rf $(WHEEL_DIR)
	$(MATURIN) build --profile $(CARGO_PROFILE) --quiet --out $(WHEEL_DIR) --interpreter $(PYTHON)

$(BIN)/python: | $(UV)
	$(UV) venv --quiet --seed --python $(PYTHON) $(VENV)

$(RLLIB_VENV)/bin/python: | $(UV)
	$(UV) venv --quiet --seed --python $(PYTHON) $(RLLIB_VENV)

install: wheel $(BIN)/python ## .venv with the benchmark's locked dependencies and the wheel
	$(UV_INSTALL) $(BIN)/python -r requirements/benchmark.txt
	$(UV_INSTALL) $(BIN)/python --no-deps --reinstall $(WHEEL_DIR)/*.whl

install-dev: wheel $(BIN)/python ## .venv with every extra but rllib, the test and lint tools, and the wheel
	$(UV_INSTALL) $(BIN)/python -r requirements/dev.txt
	$(UV_INSTALL) $(BIN)/python --no-deps --reinstall $(WHEEL_DIR)/*.whl

# ray pins its own, older gymnasium (1.2.2 at ray 2.61): a second venv with the rllib extra runs
# the tests marked `rllib` (ray) and `gymnasium_compat` (the Gymnasium API against that version).
install-rllib: wheel $(RLLIB_VENV)/bin/python ## .venv-rllib with the rllib extra, the test tools and the wheel
	$(UV_INSTALL) $(RLLIB_VENV)/bin/python -r requirements/rllib.txt
	$(UV_INSTALL) $(RLLIB_VENV)/bin/python --no-deps --reinstall $(WHEEL_DIR)/*.whl

# --lib: env-core's tests are its unit tests (it has no doctests, and the harness binary has no
# tests), so cargo compiles the crate once for them, not a second time as a library for
# doctests; the throughput harness reuses the wheel's build (benches/throughput.py).
rust-test: ## cargo test of env-core
	cargo test --profile $(CARGO_PROFILE) -p env-core --lib

# rustfmt and clippy (warnings are errors) over both crates; ruff (pyproject.toml's [tool.ruff])
# and its formatter; mypy over the package ([tool.mypy]) and stubtest of the hand-kept stub
# _core.pyi against the module; import-linter's layer contracts ([tool.importlinter]).
lint: install-dev ## rustfmt, clippy, ruff, mypy, stubtest, import-linter
	cargo fmt --all -- --check
	cargo clippy --profile $(CARGO_PROFILE) --all-targets -p env-core -p suspension-gym-python -- -D warnings
	$(BIN)/python -m ruff check python tests examples benches docs/conf.py
	$(BIN)/python -m ruff format --check python tests examples benches docs/conf.py
	$(BIN)/python -m mypy
	$(BIN)/python -m mypy.stubtest suspension_gym._core --mypy-config-file pyproject.toml
	$(BIN)/lint-imports

docs: install-dev ## build the documentation site into docs/_build/html (warnings are errors)
	$(BIN)/python -m sphinx -W --keep-going -q -b html docs docs/_build/html

py-test: install-dev ## pytest in .venv on JOBS (2) workers: all but the tests marked rllib
	SUSPENSION_GYM_CARGO_PROFILE=$(CARGO_PROFILE) $(BIN)/python -m pytest -q -n $(JOBS) -m "not rllib"

py-test-rllib: install-rllib ## pytest in .venv-rllib: the tests marked rllib or gymnasium_compat
	$(RLLIB_VENV)/bin/python -c "import gymnasium, ray; print('rllib venv: gymnasium', gymnasium.__version__, 'ray', ray.__version__)"
	$(RLLIB_VENV)/bin/python -m pytest -q -m "rllib or gymnasium_compat"

readme-table: install-dev ## write the tracks' leaderboards (README table, baselines/results/leaderboards.md) from the recorded reports
	$(BIN)/python -m suspension_gym.benchmark.leaderboard

LOCK = $(UV) pip compile --quiet --upgrade pyproject.toml --python-version 3.11
lock: $(UV) ## refresh requirements/{dev,benchmark,rllib}.txt from pyproject.toml (newest releases)
	$(LOCK) --extra dev -o requirements/dev.txt
	$(LOCK) --extra benchmark -c requirements/dev.txt -o requirements/benchmark.txt
	$(LOCK) --extra rllib --extra test -o requirements/rllib.txt

clean: ## remove the venvs, the build and the benchmark's output
	rm -rf $(VENV) $(RLLIB_VENV) $(TOOLS) target results
