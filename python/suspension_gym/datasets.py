"""Rollouts as Minari datasets: :mod:`suspension_gym.integrations.minari` under the path the docs
use (and ``python -m suspension_gym.datasets``)."""

import sys

from .integrations import minari as _module
from .integrations.minari import *  # noqa: F403

if __name__ == "__main__":
    sys.exit(_module.main())
sys.modules[__name__] = _module  # one module under both names
