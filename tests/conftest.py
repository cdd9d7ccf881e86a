"""The suite, laid out like the package: envs/, policies/, benchmark/, training/,
integrations/ and remote/, throughput/ for the benches, and at the top the README and docs
blocks, the examples and the installed wheel. The markers are declared in pyproject.toml:
``rllib`` (runs in .venv-rllib only) and ``gymnasium_compat`` (in both venvs); ``make test``
runs the suite on two pytest-xdist workers."""
