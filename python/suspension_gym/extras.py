"""The optional dependencies: the extra that installs each one, and the check a command makes
before it starts work that needs them (pyproject.toml's ``[project.optional-dependencies]``)."""

from __future__ import annotations

import importlib.util

#: The extra that installs each optional module, by import name.
EXTRA_OF = {
    "matplotlib": "benchmark",
    "adjustText": "benchmark",
    "tqdm": "benchmark",
    "pygame": "render",
    "moviepy": "render",
    "stable_baselines3": "train",
    "cma": "train",
    "grpc": "serve",
    "dm_env_rpc": "serve",
    "minari": "datasets",
    "numba": "bench",
    "ray.rllib": "rllib",
}


class MissingExtraError(ImportError):
    """An optional dependency is not installed; the message names the extra that installs it."""


def is_installed(module: str) -> bool:
    """Whether `module` can be imported (found on the path; not imported)."""
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a parent package missing, or a module blocked in sys.modules
        return False


def missing(*modules: str) -> tuple[str, ...]:
    """Those of `modules` that are not installed."""
    return tuple(m for m in modules if not is_installed(m))


def install_hint(modules: tuple[str, ...] | list[str]) -> str:
    """The command that installs `modules`: ``pip install "suspension-gym[extra,...]"``."""
    extras = sorted({EXTRA_OF[m] for m in modules})
    return f'pip install "suspension-gym[{",".join(extras)}]"'


def require(purpose: str, *modules: str) -> None:
    """Raise :class:`MissingExtraError` unless every one of `modules` is installed:
    "`purpose` needs X, which is not installed: pip install ..."."""
    absent = missing(*modules)
    if absent:
        names = ", ".join(absent)
        verb = "is" if len(absent) == 1 else "are"
        raise MissingExtraError(f"{purpose} needs {names}, which {verb} not installed: {install_hint(absent)}")
