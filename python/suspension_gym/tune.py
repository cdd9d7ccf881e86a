"""``python -m suspension_gym.tune``: :mod:`suspension_gym.benchmark.tune`, also under this path."""

import sys

from .benchmark import tune as _module
from .benchmark.tune import *  # noqa: F403

if __name__ == "__main__":
    sys.exit(_module.main())
sys.modules[__name__] = _module  # one module under both names
