"""Road profiles: ISO 8608 random roads, synthesised in Rust.

The thesis' bump road (eq 5.1) is available through ``simulate(road="bump")`` and the envs."""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _core

#: ISO 8608 road classes, smoothest first.
CLASSES = ("A", "B", "C", "D", "E", "F", "G", "H")


def class_gd_n0(road_class: str) -> float:
    """Geometric-mean Gd(n0) of an ISO 8608 class (m^3): A = 16e-6, each class x4."""
    return _core.class_gd_n0(road_class)


def iso8608(
    road_class: str | None = None,
    length: float = 250.0,
    dx: float = 0.05,
    seed: int = 0,
    **options: Any,
) -> np.ndarray:
    """Heights (m) of an ISO 8608 random profile, ``round(length / dx)`` samples spaced ``dx`` m.

    Random-phase spectral synthesis (thesis eq 5.12) by one inverse FFT; the profile is periodic.
    ``road_class`` is "A".."H" (default "C"); alternatively ``gd_n0`` (m^3) or ``thesis_k``
    (3..9, eq 5.13). Further options: ``waviness`` (2), ``n_min`` / ``n_max`` (0.011 / 2.83
    cycles/m), ``spectral_weighting`` ("bin_integral" or "point_sample").
    The same seed gives the same profile, bit for bit.
    """
    if road_class is not None:
        options["road_class"] = road_class
    return _core.iso8608_profile(length=length, dx=dx, seed=seed, **options)
