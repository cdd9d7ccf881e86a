"""``python -m suspension_gym.train``: :mod:`suspension_gym.training.train`, also under this path."""

import sys

from .training import train as _module
from .training.train import *  # noqa: F403

if __name__ == "__main__":
    sys.exit(_module.main())
sys.modules[__name__] = _module  # one module under both names
