"""Checkpoints of a training run, written so that a run killed at any moment resumes from the
last complete one (``suspension-gym-train --resume DIR``)."""

from __future__ import annotations

import json
import os
import pathlib
import shutil
from collections.abc import Callable
from typing import Any

#: The file in the run directory that names its last complete checkpoint.
POINTER = "checkpoint.json"


def write(out: pathlib.Path, timesteps: int, fill: Callable[[pathlib.Path], None], state: dict[str, Any]) -> pathlib.Path:
    """Write the checkpoint of `timesteps` into `out`: `fill` writes the files into a fresh
    directory, which is renamed into place complete, then :data:`POINTER` is replaced by one
    naming it (with `state`), then the older checkpoints go. A kill at any point leaves the
    pointer on a complete checkpoint."""
    name = f"checkpoint-{timesteps}"
    staging = out / f".{name}.partial"
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    fill(staging)
    final = out / name
    shutil.rmtree(final, ignore_errors=True)
    staging.rename(final)
    pointer = out / (POINTER + ".partial")
    pointer.write_text(json.dumps({"checkpoint": name, "timesteps": timesteps, **state}, indent=2) + "\n")
    os.replace(pointer, out / POINTER)
    for old in out.glob("checkpoint-*"):
        if old.name != name and old.is_dir():
            shutil.rmtree(old, ignore_errors=True)
    return final


def latest(out: pathlib.Path) -> tuple[pathlib.Path, dict[str, Any]]:
    """The last complete checkpoint of the run in `out` and its state; ValueError naming what is
    missing when there is none."""
    pointer = out / POINTER
    if not pointer.is_file():
        raise ValueError(f"{out} has no {POINTER}: not a run directory, or killed before its first checkpoint")
    state = json.loads(pointer.read_text())
    directory = out / state["checkpoint"]
    if not directory.is_dir():
        raise ValueError(f"{pointer} names {directory}, which is missing")
    return directory, state


def clear(out: pathlib.Path) -> None:
    """Remove the checkpoints of a finished run (its artefacts are in `out`)."""
    (out / POINTER).unlink(missing_ok=True)
    for old in [*out.glob("checkpoint-*"), *out.glob(".checkpoint-*.partial")]:
        shutil.rmtree(old, ignore_errors=True)
