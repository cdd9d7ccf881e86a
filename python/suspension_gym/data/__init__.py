"""The package's data, found with :mod:`importlib.resources` so that an installed wheel has it:
the tuned gains (``tuned_gains.json``, written by ``python -m suspension_gym.tune``), the shipped
agents (``agents/``, their recipes in ``agents/README.md``) and the recorded clairvoyant bounds
(``bounds/``, the benchmark's cache of its suites' episodes)."""

from __future__ import annotations

import importlib.resources
import pathlib

#: The source checkout's copy of this directory, relative to the repository root: where
#: ``python -m suspension_gym.tune`` writes by default, and the recorded reports' runs their
#: bounds (``--bounds-cache``). An installed package reads its own copy: ``make install``
#: (or ``make install-dev``) puts the checkout's into ``.venv``.
CHECKOUT_DIR = pathlib.Path("python") / "suspension_gym" / "data"


def root() -> pathlib.Path:
    """This directory as a path (the package is installed unzipped, as maturin's wheels are)."""
    return pathlib.Path(str(importlib.resources.files(__name__)))


def tuned_gains_file() -> pathlib.Path:
    """The shipped tuned-gains file."""
    return root() / "tuned_gains.json"


def agents_dir() -> pathlib.Path:
    """The directory of the shipped agents, one subdirectory each."""
    return root() / "agents"


def bounds_dir() -> pathlib.Path:
    """The recorded clairvoyant bounds of the benchmark's suites (every model's, one file each)."""
    return root() / "bounds"
