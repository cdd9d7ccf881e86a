"""The suite, laid out like the package: envs/, policies/, benchmark/, training/,
integrations/ and remote/, throughput/ for the benches, and at the top the README and docs
blocks, the examples and the installed wheel. The markers are declared in pyproject.toml:
``rllib`` (runs in .venv-rllib only) and ``gymnasium_compat`` (in both venvs); ``make test``
runs the suite on two pytest-xdist workers."""

import os

import pytest


@pytest.fixture(autouse=True, scope="session")
def sb3_logs_in_pytests_temporary_directory(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Stable-Baselines3 makes a log directory for every run not told where to log
    (``$SB3_LOGDIR``, else a new ``SB3-<time>`` in the system's temporary directory, left
    there): the suite's, the example scripts' it starts included, go under pytest's temporary
    directory, which pytest prunes."""
    os.environ.setdefault("SB3_LOGDIR", str(tmp_path_factory.mktemp("sb3_logs")))
