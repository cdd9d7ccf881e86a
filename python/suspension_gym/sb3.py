"""Stable-Baselines3's VecEnv over the native vector env: :mod:`suspension_gym.integrations.sb3` under the path the docs use."""

import sys

from .integrations import sb3 as _module
from .integrations.sb3 import *  # noqa: F403

sys.modules[__name__] = _module  # one module under both names
