"""The environment ids in Ray Tune's registry, so that RLlib's env runners (processes of their
own, which never ran ``import suspension_gym``) make ``config.environment(HALF_CAR_ID)``.

:func:`install` (run by ``import suspension_gym``) registers the ids with
``ray.tune.registry.register_env`` as soon as that module is imported, now or later; the
registry ships the creator (:func:`make_env`, pickled by reference) to every Ray process, whose
unpickling imports suspension_gym there. Ray itself is never imported here.
"""

from __future__ import annotations

import functools
import importlib.abc
import importlib.machinery
import sys
import warnings
from collections.abc import Mapping, Sequence
from types import ModuleType
from typing import Any

import gymnasium as gym

#: The module whose import triggers the registration.
TUNE_REGISTRY = "ray.tune.registry"


def make_env(env_id: str, config: Mapping[str, Any]) -> Any:
    """RLlib's creator of `env_id`: the native vector env when RLlib passes ``num_envs`` (its
    ``gym_env_vectorize_mode="vector_entry_point"``), else one single env (its default, a
    SyncVectorEnv of them); the other keys are the environment's keywords. (Unpickled in a Ray
    process, it imports suspension_gym there, which registers the gymnasium ids.)"""
    kwargs = dict(config)
    num_envs = kwargs.pop("num_envs", None)
    if num_envs is None:
        kwargs.pop("num_threads", None)  # a vector-env keyword; a single env takes none
        return gym.make(env_id, **kwargs)
    return gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)


def register(registry: ModuleType, env_ids: Sequence[str]) -> None:
    """Register each of `env_ids` with Ray Tune's `registry` module."""
    for env_id in env_ids:
        registry.register_env(env_id, functools.partial(make_env, env_id))


class _AfterImport(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Runs a callback on a module right after its import (a post-import hook), then leaves."""

    def __init__(self, name: str, callback: Any) -> None:
        self.name, self.callback = name, callback
        self.loader: Any = None

    def find_spec(self, fullname: str, path: Any, target: Any = None) -> importlib.machinery.ModuleSpec | None:
        if fullname != self.name:
            return None
        sys.meta_path.remove(self)
        for finder in sys.meta_path:
            spec = finder.find_spec(fullname, path, target)
            if spec is not None:
                break
        else:
            return None
        if spec.loader is None:
            return spec
        self.loader, spec.loader = spec.loader, self
        return spec

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType | None:
        return self.loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        spec = module.__spec__
        assert spec is not None  # set by the import system before exec_module
        module.__loader__ = spec.loader = self.loader
        self.loader.exec_module(module)
        self.callback(module)


def install(env_ids: Sequence[str]) -> None:
    """Register `env_ids` with Ray Tune's registry: now if it is imported, else when it is."""
    callback = functools.partial(_register_quietly, env_ids=tuple(env_ids))
    module = sys.modules.get(TUNE_REGISTRY)
    if module is not None:
        callback(module)
    elif not any(isinstance(f, _AfterImport) for f in sys.meta_path):
        sys.meta_path.insert(0, _AfterImport(TUNE_REGISTRY, callback))


def _register_quietly(module: ModuleType, env_ids: tuple[str, ...]) -> None:
    try:
        register(module, env_ids)
    except Exception as error:  # a Ray whose registry differs: the "suspension_gym:<id>" form still works
        warnings.warn(f"suspension_gym: not registered with Ray Tune ({error!r})", stacklevel=2)
