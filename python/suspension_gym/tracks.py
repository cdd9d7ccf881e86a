"""The benchmark's tracks: :mod:`suspension_gym.benchmark.tracks` under the path the docs use."""

import sys

from .benchmark import tracks as _module
from .benchmark.tracks import *  # noqa: F403

sys.modules[__name__] = _module  # one module under both names
